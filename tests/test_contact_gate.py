"""The contact gate pairs rows one to one by what they are (a contact's rows by contact and row within it,
others by type, element and ordinal): a permutation of the rows within each world (what Steel's atomic slot
reservation does on CUDA) with stale values in the free-body rows' absent halves passes bit for bit, a planted
error of 1e-3 in any compared quantity fails, and a row one side lacks fails with its identity named; the same
for the propagation plan's rows, active bodies and per-body responses."""

from __future__ import annotations

import numpy as np
import pytest

from newton_branch.adapters.contact import gate

WORLDS, DOFS, BODIES = 3, 7, 4


def keys(*rows) -> np.ndarray:
    """``(n, 4)`` ``gate.row_keys``: ``("c", contact, r)`` a contact's row ``r``, ``("o", type, element)`` another
    row (its ordinal counted here, per type and element, in the order given)."""
    out, seen = [], {}
    for kind, a, b in rows:
        if kind == "c":
            out.append((0, a, b, 0))
        else:
            out.append((1, a, b, seen.get((a, b), 0)))
            seen[(a, b)] = seen.get((a, b), 0) + 1
    return np.array(out, np.int64).reshape(-1, 4)


def substep(rng) -> dict:
    """Synthetic ``gate.substep_arrays``: per world a few dense rows (a drive row, contact normals and tangents)
    and free-body rows, in slot order, each with its key; two dense rows alike in type and J (two contacts at
    one point); free-body rows on the ground (body b ``-1``) with their absent half left as Steel leaves it."""
    count = np.array([5, 0, 4], np.int32)
    free_count = np.array([3, 2, 0], np.int32)
    n, m = int(count.sum()), int(free_count.sum())
    J = rng.standard_normal((n, DOFS)).astype(np.float32)
    J[4] = J[1]  # world 0: two contacts' normals alike
    row_type = np.array([1, 0, 2, 2, 0, 0, 2, 2, 0], np.int32)
    row_key = keys(("o", 1, 2), ("c", 0, 0), ("c", 0, 1), ("c", 0, 2), ("c", 1, 0), ("c", 2, 0), ("c", 2, 1), ("c", 2, 2), ("c", 3, 0))
    bodies = rng.integers(0, BODIES, (m, 2)).astype(np.int32)
    bodies[[0, 1, 2, 3], 1] = -1  # on the ground
    Y, diag = rng.standard_normal((n, DOFS)).astype(np.float32), rng.uniform(0.5, 2.0, n).astype(np.float32)
    Y[4], diag[4] = Y[1], diag[1]  # the same J has the same response H^-1 J^T
    return {"count": count, "row_world": np.repeat(np.arange(WORLDS), count).astype(np.int32), "row_type": row_type, "row_key": row_key,
            "J": J, "Y": Y, "diag": diag,
            "impulses": rng.uniform(0.0, 3.0, n).astype(np.float32), "joint_qd": rng.standard_normal(DOFS).astype(np.float32),
            "free_count": free_count, "free_world": np.repeat(np.arange(WORLDS), free_count).astype(np.int32),
            "free_type": np.array([0, 2, 2, 0, 4], np.int32), "free_key": keys(("c", 4, 0), ("c", 4, 1), ("c", 4, 2), ("c", 5, 0), ("o", 4, 1)),
            "free_bodies": bodies,
            "free_J": rng.standard_normal((m, 12)).astype(np.float32), "free_impulses": rng.uniform(0.0, 3.0, m).astype(np.float32),
            **propagation(rng)}


def propagation(rng) -> dict:
    """Synthetic ``gate.propagation_arrays``: per world a few propagation rows and the active bodies (those on
    the rows, ``gate.active_bodies``) with their exact and split responses (split = exact + a positive
    semi-definite term)."""
    count = np.array([2, 3, 0], np.int32)
    p = int(count.sum())
    world = np.repeat(np.arange(WORLDS), count).astype(np.int32)
    bodies = rng.integers(-1, BODIES, (p, 2)).astype(np.int32)
    bodies[:, 0] = rng.integers(0, BODIES, p)  # every row on a body (a row on two static sides is not made)
    bodies[[0, 2], 1] = -1  # on the ground
    active, body_count = gate.active_bodies(world, bodies, WORLDS)
    exact = rng.standard_normal((len(active), 6, 6)).astype(np.float32)
    extra = rng.standard_normal((len(active), 6, 2)).astype(np.float32)
    return {"prop_count": count, "prop_body_count": body_count, "prop_world": world, "prop_type": np.array([0, 2, 0, 2, 2], np.int32),
            "prop_key": keys(("c", 6, 0), ("c", 6, 1), ("c", 7, 0), ("c", 7, 1), ("c", 7, 2)), "prop_bodies": bodies, "prop_J": rng.standard_normal((p, 12)).astype(np.float32),
            "prop_impulses": rng.uniform(0.0, 3.0, p).astype(np.float32), "prop_eff_mass": rng.uniform(0.5, 2.0, p).astype(np.float32),
            "prop_active": active, "response": exact, "response_split": exact + extra @ np.swapaxes(extra, 1, 2)}


def permuted(a: dict, rng) -> dict:
    """The same rows in another slot order within each world (the dense and free-body rows apart): a random
    rotation by 1 .. n - 1 slots of every world with n >= 2 rows, so that no world keeps its order."""

    def rotated(rows):
        return np.roll(rows, int(rng.integers(1, len(rows)))) if len(rows) > 1 else rows

    out = {k: v.copy() for k, v in a.items()}
    for world_key, fields in (("row_world", ("row_type", "row_key", "J", "Y", "diag", "impulses")),
                              ("free_world", ("free_type", "free_key", "free_bodies", "free_J", "free_impulses")),
                              ("prop_world", ("prop_type", "prop_key", "prop_bodies", "prop_J", "prop_impulses", "prop_eff_mass"))):
        order = np.concatenate([rotated(np.flatnonzero(a[world_key] == w)) for w in range(len(a["count"]))]).astype(np.int64)
        for f in fields:
            out[f] = a[f][order]
    return out


def stale(a: dict, rng) -> dict:
    """``a`` with whatever values in the free-body and propagation rows' halves that have no body (``-1``): what
    Steel leaves there (it zeroes ``_mf_J_a`` / ``_mf_J_b`` once and writes a side only where it has a body, so a
    ground contact's absent half holds the row that used that slot before, another one in each solver)."""
    out = {k: v.copy() for k, v in a.items()}
    for jac, bodies in (("free_J", "free_bodies"), ("prop_J", "prop_bodies")):
        for side in range(2):
            absent = out[bodies][:, side] < 0
            out[jac][absent, 6 * side : 6 * side + 6] = rng.standard_normal((int(absent.sum()), 6)).astype(np.float32)
    return out


def test_a_slot_permutation_with_stale_absent_halves_passes_bit_for_bit(rng):
    """Rows paired one to one by identity (``row_keys``), whatever their slots, and a free-body row's J compared
    only on its sides with a body: the same rows in other slots with other leftovers in the absent halves pass
    at tolerance 0. At 89bb7c0 the gate paired free rows by the nearest whole J, so the leftovers failed it
    (native against native in the cube pile on CUDA: ``free rows differ: native's row 72 ... has no row of ours
    with the same identity and J within 0.0002``)."""
    native = substep(rng)
    ours = stale(permuted(native, rng), rng)
    assert (native["free_bodies"] < 0).any() and (native["prop_bodies"] < 0).any()
    assert not np.array_equal(ours["J"], native["J"]) and not np.array_equal(ours["free_J"], native["free_J"])
    passed, why, worst = gate.compare_substep(native, ours)
    assert passed and worst == 0.0 and why.startswith("every array within the gate; rows in other slots"), why
    assert gate.compare_substep(native, ours, tolerance=0.0)[0]  # bit for bit through the pairing
    assert gate.verdict([(native, ours), (native, stale(permuted(native, rng), rng))])[0]
    same = stale(native, rng)  # the same slots: the impulses are gated too
    assert gate.compare_substep(native, same, tolerance=0.0) == (True, "every array within the gate", 0.0)
    present = np.flatnonzero(native["free_bodies"][:, 1] >= 0)
    wrong = {k: v.copy() for k, v in same.items()}
    wrong["free_J"][present[0], 6] += np.float32(1e-3 * max(1.0, float(np.abs(gate.present_J(native, "free")).max())))  # a body's side
    passed, why, _ = gate.compare_substep(native, wrong)
    assert not passed and "free_J differs by 1." in why, why


SLOT_FREE = ("J", "free_J", "prop_J", "Y", "diag", "prop_eff_mass", "response", "response_split")  # gated whatever the slots


@pytest.mark.parametrize("key", [*SLOT_FREE, "impulses", "free_impulses", "joint_qd", "prop_impulses"])
def test_a_planted_error_of_1e_3_fails(key, rng):
    """The responses (and the Jacobians, on the sides with a body) are gated whatever the slots, also with
    stale absent halves; the impulses and joint velocities where both hold the rows in one order (Steel's
    sweep order moves them)."""
    native = substep(rng)
    ours = stale(permuted(native, rng), rng) if key in SLOT_FREE else {k: v.copy() for k, v in native.items()}
    row = int(rng.integers(len(ours[key])))
    family = {"free_J": "free", "prop_J": "propagation"}.get(key)
    magnitude = np.abs(native[key] if family is None else gate.present_J(native, family)).max()
    ours[key].reshape(len(ours[key]), -1)[row, 0] += np.float32(1e-3 * max(1.0, float(magnitude)))  # column 0: side a, a body
    passed, why, worst = gate.compare_substep(native, ours)
    assert not passed and why.startswith(f"{key} differs by 1.0") and worst >= 0.98e-3, why  # and its sums per dof / body
    ok, reason, _ = gate.verdict([(native, permuted(native, rng)), (native, ours)])
    assert not ok and reason.startswith("substep 2: " + key), reason


def test_impulses_in_another_sweep_order_are_reported_not_gated(rng):
    """Rows in other slots: Steel's Gauss-Seidel sweep saw another order, so impulses 5% apart (what two
    native solvers show on CUDA) pass with the difference named; the responses stay gated."""
    native = substep(rng)
    ours = permuted(native, rng)
    ours["impulses"] *= np.float32(1.05)
    ours["joint_qd"] += np.float32(0.05)
    passed, why, worst = gate.compare_substep(native, ours)
    assert passed and worst == 0.0 and "not gated (" in why, why
    ours["Y"][0, 0] += np.float32(1e-3 * max(1.0, float(np.abs(native["Y"]).max())))
    assert gate.compare_substep(native, ours)[1].startswith("Y differs")


def test_a_row_one_side_lacks_fails_naming_it(rng):
    """A row of native that ours lacks (another contact, another row of it, another kind), or that ours holds
    with another type or other bodies, fails with its identity named."""
    native = substep(rng)
    ours = permuted(native, rng)
    ours["row_key"][ours["row_key"][:, 1:3].tolist().index([2, 1])] = (0, 9, 1, 0)  # contact 2's tangent is contact 9's
    passed, why, worst = gate.compare_substep(native, ours)
    assert not passed and worst == float("inf") and why == "dense rows differ: native's row 6 (world 2, contact 2 row 1) has no row of ours " \
        "with the same identity", why
    drive = permuted(native, rng)
    drive["row_key"][np.flatnonzero(drive["row_key"][:, 0] == 1)[0]] = (1, 1, 3, 0)  # the drive row on another dof
    assert gate.compare_substep(native, drive)[1] == "dense rows differ: native's row 0 (world 0, type 1 on element 2 #0) has no row of " \
        "ours with the same identity"
    retyped = permuted(native, rng)
    retyped["row_type"][retyped["row_key"][:, 1:3].tolist().index([0, 0])] = 2
    assert gate.compare_substep(native, retyped)[1].startswith("dense rows differ: native's row 1 (world 0, contact 0 row 0) has row_type [0]")
    other = permuted(native, rng)
    other["free_bodies"][0, 0] = BODIES + 5
    assert "free rows differ" in gate.compare_substep(native, other)[1] and "free_bodies" in gate.compare_substep(native, other)[1]
    twice = {k: v.copy() for k, v in native.items()}
    twice["free_key"][1] = twice["free_key"][0]
    assert gate.compare_substep(native, twice)[1] == "free rows: two rows of ours have one identity"
    fewer = permuted(native, rng)
    fewer["count"] = fewer["count"] + np.array([0, 1, 0], np.int32)
    assert gate.compare_substep(native, fewer)[1].startswith("counts per world")
    prop = permuted(native, rng)
    prop["prop_bodies"][1, 1] = BODIES + 5
    assert "propagation rows differ" in gate.compare_substep(native, prop)[1]
    bodies = permuted(native, rng)
    bodies["prop_active"] = bodies["prop_active"] + np.array([0, 1], np.int32)
    assert gate.compare_substep(native, bodies)[1] == "the propagation plan's active bodies differ from native's"


def test_the_active_bodies_are_the_rows_bodies_and_no_response_is_no_verdict(rng):
    """``gate.active_bodies``: each world's bodies on either side of its propagation rows, sorted, ``-1``
    dropped. Where both solvers left an active body's response zero (what an empty active-body list does: on
    CUDA Steel fills none, and at 89bb7c0 the adapter read it) the gate gives no verdict and says why, rather
    than passing two equal wrong effective masses; a world with rows but no active body is refused too."""
    world = np.array([0, 0, 2], np.int32)
    bodies = np.array([[3, -1], [1, 3], [-1, 0]], np.int32)
    active, count = gate.active_bodies(world, bodies, WORLDS)
    assert active.tolist() == [[0, 1], [0, 3], [2, 0]] and count.tolist() == [2, 0, 1]
    native = substep(rng)
    assert gate.compare_substep(native, permuted(native, rng))[0]
    both = [{k: v.copy() for k, v in native.items()} for _ in range(2)]
    for a in both:
        a["response"][1] = 0.0
    w, b = native["prop_active"][1]
    passed, why, worst = gate.compare_substep(*both)
    assert not passed and worst == float("inf") and why.startswith(f"no verdict: both solvers left the propagation response of body {b} "
                                                                      f"(world {w}"), why
    one = {k: v.copy() for k, v in native.items()}
    one["response"][1] = 0.0
    assert gate.compare_substep(native, one)[1].startswith("response differs"), "one side's zero response is an error, not a refusal"
    empty = [{k: v.copy() for k, v in native.items()} for _ in range(2)]
    for a in empty:
        a["prop_body_count"] = np.zeros(WORLDS, np.int32)
    assert gate.compare_substep(*empty)[1].startswith("no verdict: native's world 0 has 2 propagation rows but an empty list"), \
        gate.compare_substep(*empty)[1]


def test_order_independent_sums_see_a_swapped_impulse(rng):
    """Swapping two rows' impulses (each row then carries the other's) changes ``J^T lambda``: the
    per-row and the per-dof comparisons both fail."""
    native = substep(rng)
    ours = {k: v.copy() for k, v in native.items()}
    rows = np.flatnonzero(ours["row_world"] == 2)[:2]
    ours["impulses"][rows] = ours["impulses"][rows[::-1]]
    passed, why, _ = gate.compare_substep(native, ours)
    assert not passed, why
    sums = gate._dof_impulses(native), gate._dof_impulses(ours)
    assert np.abs(sums[1] - sums[0]).max() / max(1.0, np.abs(sums[0]).max()) > gate.GATE


def test_jacobians_alike_within_rounding_still_match(rng):
    """Free-running solvers build ``J`` from states a rounding apart: rows pair by identity whatever their
    ``J``, and ``J`` itself is compared through that pairing, within the gate."""
    native = substep(rng)
    ours = permuted(native, rng)
    ours["J"] += np.float32(3e-6) * rng.standard_normal(ours["J"].shape).astype(np.float32)
    ours["free_J"] += np.float32(3e-6) * rng.standard_normal(ours["free_J"].shape).astype(np.float32)
    passed, why, worst = gate.compare_substep(native, ours)
    assert passed and 0.0 < worst < 1e-4, why
    assert not gate.compare_substep(native, ours, tolerance=0.0)[0]
