"""Table II of the paper on the Unitree G1 (29 revolute joints, free root, fixed joints collapsed)."""

from __future__ import annotations

from collections import Counter

import pytest

import newton_branch as br
from newton_branch.apps.problems import ik_problem


def _summary(plan):
    r = plan.report()
    return (r.fronts, len(r.classes), r.depth, r.max_separator, r.nnz_L)


def test_single_frame_tree(g1):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, br.order.tree(ik.u))
    assert _summary(plan) == (30, 3, 11, 6, 224)
    classes = Counter()
    for c in plan.classes:
        classes[(c.n_e, c.n_s)] += len(c.fronts)
    assert classes == {(1, 6): 29, (6, 0): 1}  # 29 revolute fronts in two classes, the free root alone
    assert sorted(c[2] for c in plan.report().classes if c[0] == 1) == [6, 7]  # n_own: children of the root vs the rest


def test_single_frame_dense(g1):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, br.order.dense(ik.u))
    assert _summary(plan) == (1, 1, 1, 0, 630)
    assert plan.fronts[0].n_e == 35


@pytest.mark.parametrize("time,expected,nnz_k", [("chrono", (128, 2, 128, 35), 236), ("cyclic", (128, 3, 8, 70), 383)])
def test_trajectory_frames(g1, time, expected, nnz_k):
    ik = ik_problem(g1, frames=128)
    plan = br.plan(ik.problem, br.order.frames(ik.u, time=time))
    assert _summary(plan)[:4] == expected
    assert round(plan.nnz_L / 1000) == nnz_k  # Table II: 236 k and 383 k


def test_trajectory_tree_then_time(g1):
    """Bodies before frames: 3840 fronts, 3821 deep, separators up to 47 (Table II)."""
    ik = ik_problem(g1, frames=128)
    plan = br.plan(ik.problem, br.order.tree(ik.u))
    r = plan.report()
    assert (r.fronts, r.depth, r.max_separator) == (3840, 3821, 47)
    # Widening: the next frame's tangents ride the fronts of the current one.
    assert r.widening["by_set"]["u"] > 0
