"""The contact gate (paper Sec. V-A): after a substep from the same state, branch's responses, row counts,
impulses and joint velocities within ``GATE`` (2e-4) of native's, relative to ``max(1, max |native|)``.

``lockstep`` steps two solvers side by side, each substep from one state and one step-to-step history
(``copy_history``), ``substep_arrays`` reads what is compared back to the host, ``compare_substep`` /
``verdict`` judge it. Rows are paired one to one by what they are, never by their slot
(``row_keys``, ``match_rows``: a contact's rows by contact and row within it, Steel's ``_contact_slot[c] + r``;
the others by type, element and ordinal): Steel reserves a world's row slots with atomics, so on CUDA two
solvers stepped on the same contacts hold the same rows in different orders. What depends on the sweep order
(``ORDER_DEPENDENT``) is gated only where both solvers hold the rows in the same slots. Numpy, the
solvers read through their attributes (``copy_history`` copies arrays on their device).
"""

from __future__ import annotations

import numpy as np

GATE = 2e-4
COMPARED = ("J", "Y", "diag", "impulses", "free_impulses", "joint_qd", "dof_impulses", "body_impulses",
            "free_J", "prop_J", "prop_eff_mass", "response", "response_split", "prop_impulses")
ORDER_DEPENDENT = ("impulses", "free_impulses", "joint_qd", "dof_impulses", "body_impulses", "prop_impulses")  # the PGS sweep order moves these


def substep_arrays(solver, state, contacts=None) -> dict:
    """What the gate compares after ``solver.step(..., state, contacts, ...)`` (host copies), rows in the solver's
    slot order: per world the dense and free-body row counts; for the dense rows below the counts
    (``row_world`` their world, ``row_key`` their identity: ``row_keys``), ``row_type``, ``J``, ``Y = H^-1 J^T``,
    the diagonal ``J Y`` and the impulses; for the free-body rows ``free_world``, ``free_key``, ``free_type``,
    ``free_bodies`` ``(n, 2)``, ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``; under
    ``"propagation"`` the same of the propagation rows (``prop_*``, with each row's inverse effective mass) and the
    per-world active bodies (``prop_active``: ``(world, body)`` read from those rows) with their exact and split
    responses (``propagation_arrays``). ``contacts``: the step's ``newton.Contacts`` (its count), which keys each
    contact's rows by the contact; without it every row is keyed as a non-contact row."""
    if getattr(solver, "_sparse_mass_matrix_size", None) is not None:
        raise ValueError(f"{type(solver).__name__} runs Steel's sparse mass path (CUDA), which keeps no world J / Y rows to compare; "
                         "gate against Steel pinned to its dense path (adapters.contact.native_dense)")
    routed = contact_rows(solver, contacts)
    count = solver._constraint_count.numpy().copy()
    Y = solver._Y_world.numpy()
    rows = np.arange(Y.shape[1])[None, :] < count[:, None]
    J, row_type = solver._J_world.numpy()[rows], solver._row_type.numpy()[rows]
    nonzero = J != 0
    element = np.where(nonzero.any(axis=1), nonzero.argmax(axis=1), -1)  # a drive, limit or friction row's dof
    out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": row_type,
           "row_key": row_keys(rows, routed["dense"], row_type, element), "Y": Y[rows], "J": J, "diag": solver._diag.numpy()[rows],
           "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
    free_count = solver._mf_constraint_count.numpy().copy()
    imp = solver._mf_impulses.numpy()
    free = np.arange(imp.shape[1])[None, :] < free_count[:, None]
    free_type = solver._mf_row_type.numpy()[free]
    free_bodies = np.stack([solver._mf_body_a.numpy()[free], solver._mf_body_b.numpy()[free]], axis=-1)
    out.update(free_count=free_count, free_world=np.nonzero(free)[0].astype(np.int32), free_type=free_type, free_bodies=free_bodies,
               free_key=row_keys(free, routed["free"], free_type, free_bodies[:, 0]),
               free_J=np.concatenate([solver._mf_J_a.numpy()[free], solver._mf_J_b.numpy()[free]], axis=-1), free_impulses=imp[free])
    out.update(propagation_arrays(solver, len(count), routed["propagation"]))
    return out


CONTACT_PATH = {"dense": 0, "free": 1, "propagation": 2}  # Steel's ``_contact_path``: the row family a contact is routed to


def contact_rows(solver, contacts) -> dict:
    """Per row family, ``(worlds, slots, 2)`` int64: the ``(contact, row within it)`` that owns each row slot, ``-1``
    where no contact does. Steel gives contact ``c`` of the step (below ``contacts.rigid_contact_count``) routed to
    family ``_contact_path[c]`` the rows ``_contact_slot[c] + r``, ``r < _contact_slots_needed[c]`` (the normal, then
    its friction and torsion rows), of its world ``_contact_world[c]``; every family empty without ``contacts``."""
    tables = {"dense": solver._row_type, "free": solver._mf_row_type,
              "propagation": getattr(solver, "_propagation_row_type", None) if getattr(solver, "_propagation_active", False) else None}
    out = {f: np.full((*(t.shape if t is not None else (1, 1)), 2), -1, np.int64) for f, t in tables.items()}
    if contacts is None:
        return out
    path, slot = solver._contact_path.numpy(), solver._contact_slot.numpy()
    n = min(int(contacts.rigid_contact_count.numpy()[0]), len(path))
    needed, world = solver._contact_slots_needed.numpy()[:n].astype(np.int64), solver._contact_world.numpy()[:n]
    for family, code in CONTACT_PATH.items():
        c = np.flatnonzero((path[:n] == code) & (slot[:n] >= 0))
        if tables[family] is None or not len(c):
            continue
        k = needed[c]
        c, r = np.repeat(c, k), np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
        at = slot[c] + r
        keep = at < out[family].shape[1]
        out[family][world[c][keep], at[keep]] = np.stack([c[keep], r[keep]], axis=1)
    return out


def row_keys(rows: np.ndarray, routed: np.ndarray, row_type: np.ndarray, element: np.ndarray) -> np.ndarray:
    """``(n, 4)`` int64: the identity of each row below the counts (``rows``: ``(worlds, slots)`` bool), whatever
    slot it sits in. A contact's row is ``(0, contact, row within it, 0)`` (``routed``: ``contact_rows``);
    another row ``(1, type, element, ordinal)``: its element (a dense row's first dof with ``J != 0``, a
    free-body or propagation row's first body) and how many rows of its world with that type and element come
    before it (one articulation's or body's rows of one kind are reserved by one thread, in one order)."""
    world, _ = np.nonzero(rows)
    mine = routed[rows]
    key = np.zeros((len(world), 4), np.int64)
    contact = mine[:, 0] >= 0
    key[contact, 1:3] = mine[contact]
    other = np.flatnonzero(~contact)
    key[other, 0], key[other, 1], key[other, 2] = 1, row_type[other], element[other]
    if len(other):
        group = np.stack([world[other], row_type[other], element[other]], axis=1)
        _, inverse = np.unique(group, axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        order = np.argsort(inverse, kind="stable")  # slot order within each (world, type, element)
        first = np.searchsorted(inverse[order], inverse[order])
        ordinal = np.empty(len(other), np.int64)
        ordinal[order] = np.arange(len(other)) - first
        key[other, 3] = ordinal
    return key


def active_bodies(world: np.ndarray, bodies: np.ndarray, worlds: int) -> tuple[np.ndarray, np.ndarray]:
    """The propagation plan's active bodies read from its rows: ``(active, count)``, ``active`` ``(n, 2)`` int32
    ``(world, body)`` of every body on either side of a row (``world``: ``(rows,)``, ``bodies``: ``(rows, 2)``,
    ``-1`` none), sorted by world then body, and ``count`` ``(worlds,)`` of them per world. Steel's own list
    (``_propagation_body_list``) exists only where its CPU, colored or cached kernels need it, so the gate
    derives the set the same way on both sides."""
    pairs = np.stack([np.repeat(np.asarray(world, np.int64), 2), np.asarray(bodies, np.int64).reshape(-1)], axis=1)
    active = np.unique(pairs[pairs[:, 1] >= 0], axis=0).astype(np.int32).reshape(-1, 2)
    return active, np.bincount(active[:, 0], minlength=worlds).astype(np.int32)


def propagation_arrays(solver, worlds: int, routed: np.ndarray | None = None) -> dict:
    """The propagation plan's rows (``prop_key``: ``row_keys`` with ``routed``, ``contact_rows``' propagation
    table), active bodies (``active_bodies``) and their responses (empty without ``"propagation"``)."""
    if not getattr(solver, "_propagation_active", False):
        return {"prop_count": np.zeros(worlds, np.int32), "prop_body_count": np.zeros(worlds, np.int32),
                "prop_world": np.zeros(0, np.int32), "prop_key": np.zeros((0, 4), np.int64), "prop_type": np.zeros(0, np.int32),
                "prop_bodies": np.zeros((0, 2), np.int32),
                "prop_J": np.zeros((0, 12), np.float32), "prop_impulses": np.zeros(0, np.float32), "prop_eff_mass": np.zeros(0, np.float32),
                "prop_active": np.zeros((0, 2), np.int32), "response": np.zeros((0, 6, 6), np.float32),
                "response_split": np.zeros((0, 6, 6), np.float32)}
    count = solver._propagation_constraint_count.numpy().copy()
    imp = solver._propagation_impulses.numpy()
    rows = np.arange(imp.shape[1])[None, :] < count[:, None]
    world = np.nonzero(rows)[0].astype(np.int32)
    bodies = np.stack([solver._propagation_body_a.numpy()[rows], solver._propagation_body_b.numpy()[rows]], axis=-1)
    active, body_count = active_bodies(world, bodies, len(count))
    exact, split = solver._propagation_body_response.numpy(), solver._propagation_body_response_split.numpy()
    prop_type = solver._propagation_row_type.numpy()[rows]
    routed = np.full((*rows.shape, 2), -1, np.int64) if routed is None else routed
    return {"prop_count": count, "prop_body_count": body_count, "prop_world": world, "prop_type": prop_type,
            "prop_key": row_keys(rows, routed, prop_type, bodies[:, 0]), "prop_bodies": bodies,
            "prop_J": np.concatenate([solver._propagation_J_a.numpy()[rows], solver._propagation_J_b.numpy()[rows]], axis=-1),
            "prop_impulses": imp[rows], "prop_eff_mass": solver._propagation_eff_mass_inv.numpy()[rows], "prop_active": active,
            "response": exact[active[:, 1]], "response_split": split[active[:, 1]]}


def propagation_refusal(native: dict, ours: dict) -> str | None:
    """Why the propagation plan cannot be judged, or ``None``: a world with rows but no active body, or an
    active body whose response both sides left zero (a body that carries a row has mass, so its response
    ``(A M^-1 A^T)_bb`` is positive definite: zero on both sides means neither solver computed it, and the
    effective masses would agree at ``1 / cfm`` while both are wrong)."""
    for who, a in (("native", native), ("ours", ours)):
        empty = np.flatnonzero((a["prop_count"] > 0) & (a["prop_body_count"] == 0))
        if len(empty):
            w = int(empty[0])
            return f"no verdict: {who}'s world {w} has {int(a['prop_count'][w])} propagation rows but an empty list of active bodies"
    zero = [k for k in range(len(native["prop_active"]))
            if not np.abs(native["response"][k]).any() and not np.abs(ours["response"][k]).any()]
    if zero:
        w, b = (int(v) for v in native["prop_active"][zero[0]])
        return (f"no verdict: both solvers left the propagation response of body {b} (world {w}, one of {len(zero)} active bodies) "
                f"zero; neither computed it")
    return None


FAMILIES = {  # row family: (world, key, fields equal once paired, Jacobian, the Jacobian's bodies (6 columns each), impulses)
    "dense": ("row_world", "row_key", ("row_type",), "J", None, "impulses"),
    "free": ("free_world", "free_key", ("free_type", "free_bodies"), "free_J", "free_bodies", "free_impulses"),
    "propagation": ("prop_world", "prop_key", ("prop_type", "prop_bodies"), "prop_J", "prop_bodies", "prop_impulses"),
}


def _identity(arrays: dict, family: str) -> np.ndarray:
    """``(rows, 5)`` int64: each row's world and key (``row_keys``)."""
    world, key = FAMILIES[family][:2]
    return np.concatenate([np.asarray(arrays[world], np.int64)[:, None], np.asarray(arrays[key], np.int64).reshape(-1, 4)], axis=1)


def _describe(identity: np.ndarray) -> str:
    world, kind, a, b, c = (int(v) for v in identity)
    return f"world {world}, contact {a} row {b}" if kind == 0 else f"world {world}, type {a} on element {b} #{c}"


def match_rows(native: dict, ours: dict, family: str) -> tuple[np.ndarray, np.ndarray] | str:
    """``(native_order, our_order)``: row ``native_order[i]`` of native is row ``our_order[i]`` of ours, one to one
    by identity (world and ``row_keys``: a contact's rows by contact and row within it, others by type, element
    and ordinal), whatever slots they sit in, with the same type (and bodies); or a sentence naming a row of
    native that has no such row among ours. The Jacobians are not used to pair: they are compared after."""
    fields = FAMILIES[family][2]
    idn, ido = _identity(native, family), _identity(ours, family)
    if len(idn) != len(ido):
        return f"{family} rows: {len(ido)} against native's {len(idn)}"
    if not len(idn):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    for who, ids in (("native", idn), ("ours", ido)):
        if len(np.unique(ids, axis=0)) != len(ids):
            return f"{family} rows: two rows of {who} have one identity"
    order_n, order_o = np.lexsort(idn.T[::-1]), np.lexsort(ido.T[::-1])
    missing = np.flatnonzero((idn[order_n] != ido[order_o]).any(axis=1))
    if len(missing):
        theirs = {tuple(r) for r in ido.tolist()}
        row = next(int(i) for i in order_n if tuple(idn[i].tolist()) not in theirs)
        return f"{family} rows differ: native's row {row} ({_describe(idn[row])}) has no row of ours with the same identity"
    for f in fields:
        n, o = (np.asarray(a[f]).reshape(len(idn), -1) for a in (native, ours))
        bad = np.flatnonzero((n[order_n] != o[order_o]).any(axis=1))
        if len(bad):
            i, j = int(order_n[bad[0]]), int(order_o[bad[0]])
            return (f"{family} rows differ: native's row {i} ({_describe(idn[i])}) has {f} {n[i].tolist()}, "
                    f"ours (row {j}) {o[j].tolist()}")
    return order_n, order_o


def present_J(a: dict, family: str) -> np.ndarray:
    """A family's Jacobian rows with the halves of absent bodies (``-1``) zeroed: Steel writes a free-body or
    propagation row's side only where it has a body, so an absent half holds what the slot held before (its
    physics never reads it)."""
    _, _, _, jac, bodies, _ = FAMILIES[family]
    J = np.array(a[jac], np.float32, copy=True)
    if bodies is not None and len(J):
        for side in range(2):
            J[a[bodies][:, side] < 0, 6 * side : 6 * side + 6] = 0.0
    return J


def _dof_impulses(a: dict) -> np.ndarray:
    """``J^T lambda`` per world and dof of the dense rows: independent of the row order."""
    out = np.zeros((len(a["count"]), a["J"].shape[1]), np.float64)
    np.add.at(out, a["row_world"], a["J"].astype(np.float64) * a["impulses"][:, None])
    return out


def _body_impulses(a: dict, bodies: int) -> np.ndarray:
    """The free-body rows' impulses summed per body as 6-vectors (``J_a lambda`` on body a, ``J_b lambda``
    on body b; bodies ``-1`` dropped): independent of the row order."""
    out = np.zeros((bodies + 1, 6), np.float64)
    lam = a["free_impulses"].astype(np.float64)[:, None]
    for side in range(2):
        body = np.where(a["free_bodies"][:, side] >= 0, a["free_bodies"][:, side], bodies)
        np.add.at(out, body, a["free_J"][:, 6 * side : 6 * side + 6].astype(np.float64) * lam)
    return out[:bodies]


def compare_substep(native: dict, ours: dict, tolerance: float = GATE) -> tuple[bool, str, float]:
    """``(passed, reason, worst relative difference)`` of two ``substep_arrays``, rows paired by
    ``match_rows``; ``tolerance``: the gate (0: bit for bit, for one solver run twice).

    The responses (``J``, a free-body or propagation row's only on the sides with a body: ``present_J``;
    ``Y``, the diagonal) and the row counts are gated always. The impulses and
    what follows from them (joint velocities, impulse sums) are gated where both solvers swept the rows
    in one order (the same slots); Steel's projected Gauss-Seidel sweep depends on the order (two native
    solvers in other slot orders part by about 5% in the joint velocities on CUDA), so where the orders
    differ they are reported in ``reason``, not gated: compare those under ``deterministic=RUN_TO_RUN``."""
    for key in ("count", "free_count", "prop_count", "prop_body_count"):
        if not np.array_equal(native[key], ours[key]):
            return False, f"{key.replace('_', ' ')}s per world {ours[key].tolist()} against native {native[key].tolist()}", float("inf")
    matched = {}
    for family in FAMILIES:
        m = match_rows(native, ours, family)
        if isinstance(m, str):
            return False, m, float("inf")
        matched[family] = m
    if not np.array_equal(native["prop_active"], ours["prop_active"]):
        return False, "the propagation plan's active bodies differ from native's", float("inf")
    refusal = propagation_refusal(native, ours)
    if refusal is not None:
        return False, refusal, float("inf")
    same_order = all(np.array_equal(n, o) for n, o in matched.values())
    (dn, do), (fn, fo), (pn, po) = matched["dense"], matched["free"], matched["propagation"]
    bodies = 1 + int(max(native["free_bodies"].max(initial=-1), ours["free_bodies"].max(initial=-1)))
    pairs = {"J": (native["J"][dn], ours["J"][do]), "Y": (native["Y"][dn], ours["Y"][do]), "diag": (native["diag"][dn], ours["diag"][do]),
             "impulses": (native["impulses"][dn], ours["impulses"][do]),
             "free_impulses": (native["free_impulses"][fn], ours["free_impulses"][fo]), "joint_qd": (native["joint_qd"], ours["joint_qd"]),
             "dof_impulses": (_dof_impulses(native), _dof_impulses(ours)),
             "body_impulses": (_body_impulses(native, bodies), _body_impulses(ours, bodies)),
             "free_J": (present_J(native, "free")[fn], present_J(ours, "free")[fo]),
             "prop_J": (present_J(native, "propagation")[pn], present_J(ours, "propagation")[po]),
             **{key: (native[key][pn], ours[key][po]) for key in ("prop_eff_mass", "prop_impulses")},
             "response": (native["response"], ours["response"]), "response_split": (native["response_split"], ours["response_split"])}
    worst, beyond, ungated = 0.0, [], 0.0
    for key in COMPARED:
        a, b = pairs[key]
        scale = max(1.0, float(np.abs(a).max(initial=0.0)))
        err = float(np.abs(b.astype(np.float64) - a).max(initial=0.0)) / scale
        if key in ORDER_DEPENDENT and not same_order:
            ungated = max(ungated, err)
            continue
        worst = max(worst, err)
        if err > tolerance:
            beyond.append(f"{key} differs by {err:.2e} (relative to {scale:.3g}) > {tolerance:g}")
    why = ", ".join(beyond) or "every array within the gate"
    if not same_order:
        why += (f"; rows in other slots (Steel's atomic reservation): impulses and joint velocities, which depend on the sweep order, "
                f"not gated ({ungated:.1e} apart)")
    return worst <= tolerance, why, worst


def _fields(obj) -> dict:
    """An object's attributes by name: a Warp struct instance's fields, else its ``__dict__``."""
    cls = getattr(obj, "_cls", None)
    if cls is not None and isinstance(getattr(cls, "vars", None), dict):
        return {name: getattr(obj, name) for name in cls.vars}
    return dict(getattr(obj, "__dict__", {}))


def _is_device_array(a) -> bool:
    """A Warp array, told by what it offers (this layer imports no Warp)."""
    return type(a).__module__.startswith("warp") and all(hasattr(a, k) for k in ("assign", "numpy", "ptr", "shape", "size"))


def history_arrays(solver) -> dict:
    """Steel's step-to-step history of ``solver``, Warp arrays by attribute path: the persistent friction
    patches (``_friction_patches``, its frames and fields two levels down: anchors carried across steps,
    released when their region unloads or slides, so they follow the impulses) and the warm start (``_ws_*``)."""
    out = {}

    def walk(obj, path: str, depth: int) -> None:
        for name, a in _fields(obj).items():
            if _is_device_array(a):
                if a.size:
                    out[f"{path}.{name}"] = a
            elif depth > 0 and a is not None and (hasattr(a, "_cls") or type(a).__module__.startswith("newton.")):
                walk(a, f"{path}.{name}", depth - 1)

    if getattr(solver, "_friction_patches", None) is not None:
        walk(solver._friction_patches, "_friction_patches", 2)
    for name, a in vars(solver).items():
        if name.startswith("_ws_") and _is_device_array(a) and a.size:
            out[name] = a
    return out


def copy_history(src, dst) -> None:
    """``history_arrays`` of ``src`` onto ``dst``'s (two Steel solvers of one model and options), in place
    (kernels and graphs keep their pointers). On CUDA two correct solvers sweep their rows in other orders
    and part in the impulses (about 5%), so from the second substep their patch anchors, hence their
    free-body friction rows, differ even from one state; stepping both from one history too gates what each
    solver does with its inputs."""
    theirs = history_arrays(dst)
    for path, a in history_arrays(src).items():
        b = theirs.get(path)
        if b is not None and b is not a and b.shape == a.shape:
            b.assign(a)


def lockstep(native, ours, worlds, substeps: int, dt: float, deterministic: bool = False) -> list[tuple[dict, dict]]:
    """``substeps`` substeps of two solvers of ``worlds`` (``ContactWorlds``), each substep of both from the
    same state (native's trajectory from the start), the same contacts and native's history (``copy_history``):
    per substep ``(native, ours)`` ``substep_arrays``. ``deterministic``: a collision pipeline that sorts its
    contacts (what comparing two lockstep runs slot by slot needs on CUDA, with Steel's ``RUN_TO_RUN``).

    Both step from one state because standing contacts are chaotic: free-running, a 1e-7 difference of
    ``Y`` (float32 rounding of another factorization) grows to 1e-4 in the impulses within a few
    substeps, as it would between any two correct solvers."""
    (s0, s_native, s_ours), control, pipeline, contacts = worlds.substep_buffers(3, deterministic=deterministic)
    pairs = []
    for _ in range(substeps):
        pipeline.collide(s0, contacts)
        copy_history(native, ours)
        native.step(s0, s_native, control, contacts, dt)
        ours.step(s0, s_ours, control, contacts, dt)
        pairs.append((substep_arrays(native, s_native, contacts), substep_arrays(ours, s_ours, contacts)))
        s0.assign(s_native)
    return pairs


def verdict(pairs, tolerance: float = GATE) -> tuple[bool, str, float]:
    """``(passed, reason, worst)`` of ``lockstep``'s pairs: every substep within the gate; the reason
    names the first substep (from 1) that is not; ``worst``: the largest relative difference."""
    worst, first = 0.0, None
    for k, (native, ours) in enumerate(pairs):
        ok, why, err = compare_substep(native, ours, tolerance)
        worst = max(worst, err)
        if not ok and first is None:
            first = f"substep {k + 1}: {why}"
    return first is None, first or f"{len(pairs)} substeps within {tolerance:g} of native (worst {worst:.1e})", worst
