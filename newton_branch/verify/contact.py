"""The contact gate (paper Sec. V-A): after a substep from the same state, branch's responses, row counts,
impulses and joint velocities within ``GATE`` (2e-4) of native's, relative to ``max(1, max |native|)``.

``lockstep`` steps two solvers side by side, each substep from one state and one step-to-step history
(``copy_history``), ``substep_arrays`` reads what is compared back to the host, ``compare_substep`` /
``verdict`` judge it. Rows are matched by what they are, never by their slot
(``match_rows``): Steel reserves a world's row slots with atomics, so on CUDA two solvers stepped on the
same contacts hold the same rows in different orders. What depends on the sweep order
(``ORDER_DEPENDENT``) is gated only where both solvers hold the rows in the same slots. Numpy, the
solvers read through their attributes (``copy_history`` copies arrays on their device).
"""

from __future__ import annotations

import numpy as np

GATE = 2e-4
COMPARED = ("J", "Y", "diag", "impulses", "free_impulses", "joint_qd", "dof_impulses", "body_impulses",
            "prop_J", "prop_eff_mass", "response", "response_split", "prop_impulses")
ORDER_DEPENDENT = ("impulses", "free_impulses", "joint_qd", "dof_impulses", "body_impulses", "prop_impulses")  # the PGS sweep order moves these


def substep_arrays(solver, state) -> dict:
    """What the gate compares after ``solver.step(..., state, ...)`` (host copies), rows in the solver's
    slot order: per world the dense and free-body row counts; for the dense rows below the counts
    (``row_world`` their world), ``row_type``, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
    impulses; for the free-body rows ``free_world``, ``free_type``, ``free_bodies`` ``(n, 2)``,
    ``free_J`` ``(n, 12)`` and ``free_impulses``; ``state.joint_qd``; under ``"propagation"`` the same of the
    propagation rows (``prop_*``, with each row's inverse effective mass) and the per-world active bodies
    (``prop_active``: ``(world, body)`` read from those rows) with their exact and split responses (``propagation_arrays``)."""
    if getattr(solver, "_sparse_mass_matrix_size", None) is not None:
        raise ValueError(f"{type(solver).__name__} runs Steel's sparse mass path (CUDA), which keeps no world J / Y rows to compare; "
                         "gate against Steel pinned to its dense path (adapters.contact.native_dense)")
    count = solver._constraint_count.numpy().copy()
    Y = solver._Y_world.numpy()
    rows = np.arange(Y.shape[1])[None, :] < count[:, None]
    out = {"count": count, "row_world": np.nonzero(rows)[0].astype(np.int32), "row_type": solver._row_type.numpy()[rows],
           "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
           "impulses": solver._impulses.numpy()[rows], "joint_qd": state.joint_qd.numpy().copy()}
    free_count = solver._mf_constraint_count.numpy().copy()
    imp = solver._mf_impulses.numpy()
    free = np.arange(imp.shape[1])[None, :] < free_count[:, None]
    out.update(free_count=free_count, free_world=np.nonzero(free)[0].astype(np.int32), free_type=solver._mf_row_type.numpy()[free],
               free_bodies=np.stack([solver._mf_body_a.numpy()[free], solver._mf_body_b.numpy()[free]], axis=-1),
               free_J=np.concatenate([solver._mf_J_a.numpy()[free], solver._mf_J_b.numpy()[free]], axis=-1), free_impulses=imp[free])
    out.update(propagation_arrays(solver, len(count)))
    return out


def active_bodies(world: np.ndarray, bodies: np.ndarray, worlds: int) -> tuple[np.ndarray, np.ndarray]:
    """The propagation plan's active bodies read from its rows: ``(active, count)``, ``active`` ``(n, 2)`` int32
    ``(world, body)`` of every body on either side of a row (``world``: ``(rows,)``, ``bodies``: ``(rows, 2)``,
    ``-1`` none), sorted by world then body, and ``count`` ``(worlds,)`` of them per world. Steel's own list
    (``_propagation_body_list``) exists only where its CPU, colored or cached kernels need it, so the gate
    derives the set the same way on both sides."""
    pairs = np.stack([np.repeat(np.asarray(world, np.int64), 2), np.asarray(bodies, np.int64).reshape(-1)], axis=1)
    active = np.unique(pairs[pairs[:, 1] >= 0], axis=0).astype(np.int32).reshape(-1, 2)
    return active, np.bincount(active[:, 0], minlength=worlds).astype(np.int32)


def propagation_arrays(solver, worlds: int) -> dict:
    """The propagation plan's rows, active bodies (``active_bodies``) and their responses (empty without
    ``"propagation"``)."""
    if not getattr(solver, "_propagation_active", False):
        return {"prop_count": np.zeros(worlds, np.int32), "prop_body_count": np.zeros(worlds, np.int32),
                "prop_world": np.zeros(0, np.int32), "prop_type": np.zeros(0, np.int32), "prop_bodies": np.zeros((0, 2), np.int32),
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
    return {"prop_count": count, "prop_body_count": body_count, "prop_world": world, "prop_type": solver._propagation_row_type.numpy()[rows],
            "prop_bodies": bodies,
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


FAMILIES = {  # row family: (world, identity fields, Jacobian field, impulses)
    "dense": ("row_world", ("row_type",), "J", "impulses"),
    "free": ("free_world", ("free_type", "free_bodies"), "free_J", "free_impulses"),
    "propagation": ("prop_world", ("prop_type", "prop_bodies"), "prop_J", "prop_impulses"),
}


def _identity(arrays: dict, family: str) -> np.ndarray:
    """``(rows, fields)`` int64: each row's world and integer identity (type; a free row's bodies)."""
    world, fields, _, _ = FAMILIES[family]
    n = len(arrays[world])
    parts = [arrays[world][:, None]] + [arrays[f].reshape(n, int(np.prod(arrays[f].shape[1:]))) for f in fields]
    return np.concatenate([np.asarray(p, np.int64) for p in parts], axis=1)


def match_rows(native: dict, ours: dict, family: str, tolerance: float = GATE) -> tuple[np.ndarray, np.ndarray] | str:
    """``(native_order, our_order)``: row ``native_order[i]`` of native is row ``our_order[i]`` of ours, the
    same world and type (a free row: bodies) and a Jacobian row within ``tolerance`` of native's (relative
    to ``max(1, max |J|)``), each row of either matched once; or a sentence naming a row of native that
    has no such row among ours.

    Bit-equal Jacobians (two solvers stepped from one state) pair at once, rows alike in everything in the
    order of their impulses; the rest pair per world and identity by the nearest Jacobian rows."""
    _, _, jac, imp = FAMILIES[family]
    idn, ido = _identity(native, family), _identity(ours, family)
    if len(idn) != len(ido):
        return f"{family} rows: {len(ido)} against native's {len(idn)}"
    if not len(idn):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    Jn, Jo = (np.ascontiguousarray(a[jac], np.float32).reshape(len(idn), -1) for a in (native, ours))  # rows exist here
    exact = [np.concatenate([i, J.view(np.int32)], axis=1) for i, J in ((idn, Jn), (ido, Jo))]
    _, key = np.unique(np.concatenate(exact), axis=0, return_inverse=True)
    key = key.reshape(-1)
    order_n, order_o = np.lexsort((native[imp], key[: len(idn)])), np.lexsort((ours[imp], key[len(idn):]))
    if np.array_equal(key[: len(idn)][order_n], key[len(idn):][order_o]):
        return order_n, order_o
    # Jacobians that differ by rounding: pair each identity group's rows by the nearest J, greedily
    allowed = tolerance * max(1.0, float(np.abs(Jn).max(initial=0.0)))
    _, group = np.unique(np.concatenate([idn, ido]), axis=0, return_inverse=True)
    group = group.reshape(-1)
    gn, go = group[: len(idn)], group[len(idn):]
    pairs_n, pairs_o = [], []
    for g in np.unique(gn):
        rn, ro = np.flatnonzero(gn == g), np.flatnonzero(go == g)
        cost = np.abs(Jn[rn][:, None, :] - Jo[ro][None, :, :]).max(axis=-1) if len(ro) else np.zeros((len(rn), 0))
        used_n, used_o = set(), set()
        for flat in np.argsort(cost, axis=None, kind="stable"):
            i, j = divmod(int(flat), len(ro))
            if i in used_n or j in used_o or cost[i, j] > allowed:
                continue
            used_n.add(i)
            used_o.add(j)
            pairs_n.append(rn[i])
            pairs_o.append(ro[j])
        if len(used_n) < len(rn):
            row = int(rn[min(set(range(len(rn))) - used_n)])
            return (f"{family} rows differ: native's row {row} (world {int(idn[row, 0])}, type {int(idn[row, 1])}) has no row of ours "
                    f"with the same identity and J within {tolerance:g}")
    return np.asarray(pairs_n, np.int64), np.asarray(pairs_o, np.int64)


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
    """``(passed, reason, worst relative difference)`` of two ``substep_arrays``, rows matched by
    ``match_rows``; ``tolerance``: the gate (0: bit for bit, for one solver run twice).

    The responses (``J``, ``Y``, the diagonal) and the row counts are gated always. The impulses and
    what follows from them (joint velocities, impulse sums) are gated where both solvers swept the rows
    in one order (the same slots); Steel's projected Gauss-Seidel sweep depends on the order (two native
    solvers in other slot orders part by about 5% in the joint velocities on CUDA), so where the orders
    differ they are reported in ``reason``, not gated: compare those under ``deterministic=RUN_TO_RUN``."""
    for key in ("count", "free_count", "prop_count", "prop_body_count"):
        if not np.array_equal(native[key], ours[key]):
            return False, f"{key.replace('_', ' ')}s per world {ours[key].tolist()} against native {native[key].tolist()}", float("inf")
    if not np.array_equal(native["prop_active"], ours["prop_active"]):
        return False, "the propagation plan's active bodies differ from native's", float("inf")
    refusal = propagation_refusal(native, ours)
    if refusal is not None:
        return False, refusal, float("inf")
    matched = {}
    for family in FAMILIES:
        m = match_rows(native, ours, family, tolerance)
        if isinstance(m, str):
            return False, m, float("inf")
        matched[family] = m
    same_order = all(np.array_equal(n, o) for n, o in matched.values())
    (dn, do), (fn, fo), (pn, po) = matched["dense"], matched["free"], matched["propagation"]
    bodies = 1 + int(max(native["free_bodies"].max(initial=-1), ours["free_bodies"].max(initial=-1)))
    pairs = {"J": (native["J"][dn], ours["J"][do]), "Y": (native["Y"][dn], ours["Y"][do]), "diag": (native["diag"][dn], ours["diag"][do]),
             "impulses": (native["impulses"][dn], ours["impulses"][do]),
             "free_impulses": (native["free_impulses"][fn], ours["free_impulses"][fo]), "joint_qd": (native["joint_qd"], ours["joint_qd"]),
             "dof_impulses": (_dof_impulses(native), _dof_impulses(ours)),
             "body_impulses": (_body_impulses(native, bodies), _body_impulses(ours, bodies)),
             **{key: (native[key][pn], ours[key][po]) for key in ("prop_J", "prop_eff_mass", "prop_impulses")},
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


def lockstep(native, ours, worlds, substeps: int, dt: float) -> list[tuple[dict, dict]]:
    """``substeps`` substeps of two solvers of ``worlds`` (``ContactWorlds``), each substep of both from the
    same state (native's trajectory from the start) and native's history (``copy_history``): per substep
    ``(native, ours)`` ``substep_arrays``.

    Both step from one state because standing contacts are chaotic: free-running, a 1e-7 difference of
    ``Y`` (float32 rounding of another factorization) grows to 1e-4 in the impulses within a few
    substeps, as it would between any two correct solvers."""
    (s0, s_native, s_ours), control, pipeline, contacts = worlds.substep_buffers(3)
    pairs = []
    for _ in range(substeps):
        pipeline.collide(s0, contacts)
        copy_history(native, ours)
        native.step(s0, s_native, control, contacts, dt)
        ours.step(s0, s_ours, control, contacts, dt)
        pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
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
