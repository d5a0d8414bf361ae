"""The matched-accuracy gate (docs/design.md) and its problem-by-problem view, on hand-made metrics."""

from __future__ import annotations

import numpy as np
import pytest

from newton_branch.adapters import ik


def metrics(position, rotation, limit):
    """An ``ik_metrics``-shaped dict from per-problem, per-end-effector errors (n, E) and violations (n,)."""
    position, rotation, limit = (np.asarray(a, np.float64) for a in (position, rotation, limit))
    return {"position_error": position, "position_rms": float(np.sqrt(np.mean(position**2))), "position_max": float(position.max()),
            "rotation_error": rotation, "rotation_rms": float(np.sqrt(np.mean(rotation**2))), "rotation_max": float(rotation.max()),
            "limit_violation": limit, "limit_max": float(limit.max()),
            "success": (position < 1e-3).all(axis=1) & (rotation < 1e-2).all(axis=1)}


def test_gate_judges_a_cell_by_its_worst_problem_and_the_comparison_says_how_many(rng):
    n = 64
    ref = metrics(rng.uniform(0, 1e-4, (n, 2)), rng.uniform(0, 1e-4, (n, 2)), np.zeros(n))
    pos, rot, lim = ref["position_error"].copy(), ref["rotation_error"].copy(), ref["limit_violation"].copy()
    a, b, c = rng.choice(n, 3, replace=False)
    pos[a, 1] += 4e-3  # one problem 4 mm worse: fails the gate on position_max
    rot[b, 0] += 1e-3 * 0.5  # within the rotation allowance: neither worse nor better
    lim[c] = 2e-5  # beyond the limit allowance
    ref_pos = ref["position_error"].copy()
    ref_pos[c, 0] += 2e-3  # the reference trails on problem c in position
    ref = metrics(ref_pos, ref["rotation_error"], ref["limit_violation"])
    ours = metrics(pos, rot, lim)
    costs = rng.uniform(1.0, 2.0, n)
    ref_costs = costs.copy()
    ref_costs[a] /= 1.05  # ours 5% worse on a: beyond 0.2% and the allowance there, not in the total
    ref_costs[(a + 1) % n] += 1e-7  # below the allowance: neither
    ref_costs[b] *= 1.001  # within 0.2%

    passed, reason = ik.matched_accuracy(ours, ref, float(costs.sum()), float(ref_costs.sum()))
    assert passed  # the total cost is within 0.2%
    passed, reason = ik.matched_accuracy(ours, ref)
    assert not passed and "position_max" in reason and "limit_max" in reason

    got = ik.compare_problems(ours, ref, costs, ref_costs)
    assert got["problems"] == n
    assert got["worse"] == 2  # a (position) and c (limit): c is also better in position, counted both ways
    assert got["better"] == 1
    assert got["worst_problem"] == a
    assert got["worst_position_excess"] == pytest.approx(4e-3, abs=1e-4)
    assert got["cost_worse"] == 1 and got["cost_better"] == 0
    assert "cost_worse" not in ik.compare_problems(ours, ref)


def test_compare_problems_refuses_different_problem_counts():
    m = metrics(np.zeros((3, 1)), np.zeros((3, 1)), np.zeros(3))
    with pytest.raises(ValueError, match="3 problems against 2"):
        ik.compare_problems(m, metrics(np.zeros((2, 1)), np.zeros((2, 1)), np.zeros(2)))
