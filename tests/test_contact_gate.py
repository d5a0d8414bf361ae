"""The contact gate matches rows by what they are: a permutation of the rows within each world (what
Steel's atomic slot reservation does on CUDA) passes, a planted error of 1e-3 in any compared quantity
fails, and a row one side lacks fails with its world and type named; the same for the propagation plan's
rows, active bodies and per-body responses."""

from __future__ import annotations

import numpy as np
import pytest

from newton_branch.adapters.contact import gate

WORLDS, DOFS, BODIES = 3, 7, 4


def substep(rng) -> dict:
    """Synthetic ``gate.substep_arrays``: per world a few dense rows (contact normals and tangents, a
    drive row) and free-body rows, in slot order; two dense rows alike in type and J (a duplicated contact)."""
    count = np.array([5, 0, 4], np.int32)
    free_count = np.array([3, 2, 0], np.int32)
    n, m = int(count.sum()), int(free_count.sum())
    J = rng.standard_normal((n, DOFS)).astype(np.float32)
    J[1] = J[0]  # world 0: two rows alike (the same contact twice)
    row_type = rng.integers(0, 3, n).astype(np.int32)
    row_type[1] = row_type[0]
    bodies = rng.integers(-1, BODIES, (m, 2)).astype(np.int32)
    Y, diag = rng.standard_normal((n, DOFS)).astype(np.float32), rng.uniform(0.5, 2.0, n).astype(np.float32)
    Y[1], diag[1] = Y[0], diag[0]  # the same row twice has the same response H^-1 J^T
    return {"count": count, "row_world": np.repeat(np.arange(WORLDS), count).astype(np.int32), "row_type": row_type, "J": J,
            "Y": Y, "diag": diag,
            "impulses": rng.uniform(0.0, 3.0, n).astype(np.float32), "joint_qd": rng.standard_normal(DOFS).astype(np.float32),
            "free_count": free_count, "free_world": np.repeat(np.arange(WORLDS), free_count).astype(np.int32),
            "free_type": rng.integers(0, 3, m).astype(np.int32), "free_bodies": bodies,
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
    active, body_count = gate.active_bodies(world, bodies, WORLDS)
    exact = rng.standard_normal((len(active), 6, 6)).astype(np.float32)
    extra = rng.standard_normal((len(active), 6, 2)).astype(np.float32)
    return {"prop_count": count, "prop_body_count": body_count, "prop_world": world, "prop_type": rng.integers(0, 3, p).astype(np.int32),
            "prop_bodies": bodies, "prop_J": rng.standard_normal((p, 12)).astype(np.float32),
            "prop_impulses": rng.uniform(0.0, 3.0, p).astype(np.float32), "prop_eff_mass": rng.uniform(0.5, 2.0, p).astype(np.float32),
            "prop_active": active, "response": exact, "response_split": exact + extra @ np.swapaxes(extra, 1, 2)}


def permuted(a: dict, rng) -> dict:
    """The same rows in another slot order within each world (the dense and free-body rows apart): a random
    rotation by 1 .. n - 1 slots of every world with n >= 2 rows, so that no world keeps its order."""

    def rotated(rows):
        return np.roll(rows, int(rng.integers(1, len(rows)))) if len(rows) > 1 else rows

    out = {k: v.copy() for k, v in a.items()}
    for world_key, fields in (("row_world", ("row_type", "J", "Y", "diag", "impulses")),
                              ("free_world", ("free_type", "free_bodies", "free_J", "free_impulses")),
                              ("prop_world", ("prop_type", "prop_bodies", "prop_J", "prop_impulses", "prop_eff_mass"))):
        order = np.concatenate([rotated(np.flatnonzero(a[world_key] == w)) for w in range(len(a["count"]))]).astype(np.int64)
        for f in fields:
            out[f] = a[f][order]
    return out


def test_a_row_permutation_passes_exactly(rng):
    native = substep(rng)
    ours = permuted(native, rng)
    assert not np.array_equal(ours["J"], native["J"]) and not np.array_equal(ours["free_J"], native["free_J"])
    passed, why, worst = gate.compare_substep(native, ours)
    assert passed and worst == 0.0 and why.startswith("every array within the gate; rows in other slots"), why
    assert gate.compare_substep(native, ours, tolerance=0.0)[0]  # bit for bit through the match
    assert gate.verdict([(native, ours), (native, permuted(native, rng))])[0]
    assert gate.compare_substep(native, {k: v.copy() for k, v in native.items()}) == (True, "every array within the gate", 0.0)


@pytest.mark.parametrize("key", ["Y", "diag", "impulses", "free_impulses", "joint_qd", "prop_eff_mass", "response", "response_split",
                                 "prop_impulses"])
def test_a_planted_error_of_1e_3_fails(key, rng):
    """The responses are gated whatever the slots; the impulses and joint velocities where both hold the
    rows in one order (Steel's sweep order moves them)."""
    native = substep(rng)
    ours = permuted(native, rng) if key in ("Y", "diag", "prop_eff_mass", "response", "response_split") else \
        {k: v.copy() for k, v in native.items()}
    row = int(rng.integers(len(ours[key])))
    ours[key].reshape(len(ours[key]), -1)[row, 0] += np.float32(1e-3 * max(1.0, float(np.abs(native[key]).max())))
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
    native = substep(rng)
    ours = permuted(native, rng)
    ours["J"][3, 2] += np.float32(1e-3)  # another row than native has: no match by type and J
    passed, why, worst = gate.compare_substep(native, ours)
    assert not passed and worst == float("inf") and "dense rows differ" in why and "world" in why, why
    other = permuted(native, rng)
    other["free_bodies"][0, 0] = BODIES + 5
    assert "free rows differ" in gate.compare_substep(native, other)[1]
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
    """Free-running solvers build ``J`` from states a rounding apart: rows pair by the nearest ``J`` of
    their world and type, within the gate, and ``J`` itself is compared through that pairing."""
    native = substep(rng)
    ours = permuted(native, rng)
    ours["J"] += np.float32(3e-6) * rng.standard_normal(ours["J"].shape).astype(np.float32)
    ours["free_J"] += np.float32(3e-6) * rng.standard_normal(ours["free_J"].shape).astype(np.float32)
    passed, why, worst = gate.compare_substep(native, ours)
    assert passed and 0.0 < worst < 1e-4, why
    assert not gate.compare_substep(native, ours, tolerance=0.0)[0]
