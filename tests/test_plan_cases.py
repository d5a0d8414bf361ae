"""Plans of hand-countable problems: chains, branches, free roots, fixed joints, free blocks."""

from __future__ import annotations

import json

import numpy as np
import pytest
import warp as wp

import newton_branch as br
from newton_branch.apps.problems import reach


@br.residual
def marker(b: br.Body, o: br.Tangent, p: wp.vec3) -> wp.vec3:
    """A body point offset by a free block (calibration)."""
    return br.position(b, p) + wp.vec3(o.value[0], o.value[1], o.value[2])


def chain_problem(parent, width, targets, X=None, instances=1):
    robot = br.Articulation(parent=parent, dof_width=width)
    u = br.tangents(robot, instances=instances)
    x = br.twists(u, X=X)
    prob = br.Problem()
    prob.add(reach, b=x[list(targets)], target=np.zeros((len(targets), 3), np.float32), offset=(0.0, 0.0, 0.0))
    prob.add(br.damping(u, weight=1e-3))
    return robot, u, x, prob


def fronts_of(plan):
    sym = plan.symbolic
    return [([sym.label(b) for b in f.eliminated], [sym.label(b) for b in f.separator], (f.n_e, f.n_s, f.n_own)) for f in plan.fronts]


def test_three_link_chain_tree():
    _, u, _, prob = chain_problem((-1, 0, 1), (1, 1, 1), [2])
    plan = br.plan(prob, br.order.tree(u))
    assert fronts_of(plan) == [
        (["u[body2]"], ["x[body1]"], (1, 6, 7)),
        (["u[body1]"], ["x[body0]"], (1, 6, 1)),
        (["u[body0]"], [], (1, 0, 0)),
    ]
    assert (plan.nnz_L, plan.depth, plan.max_separator, len(plan.classes)) == (15, 3, 6, 3)
    assert plan.levels == ((0,), (1,), (2,))
    assert [f.parent for f in plan.fronts] == [1, 2, -1]


def test_three_link_chain_dense_recipes():
    _, u, _, prob = chain_problem((-1, 0, 1), (1, 1, 1), [2])
    plan = br.plan(prob, br.order.dense(u))
    assert fronts_of(plan) == [(["u[body0]", "u[body1]", "u[body2]"], [], (3, 0, 0))]
    assert plan.nnz_L == 6
    # The reach slot acquires the body Jacobian: x2 = S0 u0 + S1 u1 + S2 u2 (no frame change).
    entries = plan.source_entries[0]
    got = sorted((plan.symbolic.label(e[2]), plan.chain_factors(e[5])) for e in entries)
    assert [(b, [f[0] + str(f[2]) for f in ch]) for b, ch in got] == [("u[body0]", ["S0"]), ("u[body1]", ["S1"]), ("u[body2]", ["S2"])]


def test_frame_changes_enter_the_chains():
    _, u, _, prob = chain_problem((-1, 0, 1), (1, 1, 1), [2], X=np.zeros((1, 3, 6, 6), np.float32))
    plan = br.plan(prob, br.order.dense(u))
    got = sorted((plan.symbolic.label(e[2]), [f[0] + str(f[2]) for f in plan.chain_factors(e[5])]) for e in plan.source_entries[0])
    assert got == [("u[body0]", ["X2", "X1", "S0"]), ("u[body1]", ["X2", "S1"]), ("u[body2]", ["S2"])]


def test_branching_tree_with_free_root():
    _, u, _, prob = chain_problem((-1, 0, 0, 1), (6, 1, 1, 1), [2, 3])
    plan = br.plan(prob, br.order.tree(u))
    assert fronts_of(plan) == [
        (["u[body3]"], ["x[body1]"], (1, 6, 7)),
        (["u[body1]"], ["x[body0]"], (1, 6, 6)),
        (["u[body2]"], ["x[body0]"], (1, 6, 6)),
        (["u[body0]"], [], (6, 0, 0)),
    ]
    assert plan.nnz_L == 7 + 7 + 7 + 21
    assert plan.levels == ((0, 2), (1,), (3,))
    assert len(plan.classes) == 3


def test_fixed_joint_has_no_front():
    _, u, _, prob = chain_problem((-1, 0, 1), (1, 0, 1), [2])
    plan = br.plan(prob, br.order.tree(u))
    assert fronts_of(plan) == [(["u[body2]"], ["x[body1]"], (1, 6, 1)), (["u[body0]"], [], (1, 0, 0))]
    assert plan.nnz_L == 8
    rec = {plan.symbolic.label(r.twist): r.front for r in plan.recoveries}
    # x2 needs u2 (front 0) and x1; x1 = x0 (fixed joint) needs u0 (front 1): x2 is known after front 0's down step.
    assert rec == {"x[body0]": 1, "x[body1]": 1, "x[body2]": 0}


def _free_block_problem():
    robot = br.Articulation(parent=(-1, 0, 1), dof_width=(1, 1, 1))
    u = br.tangents(robot)
    x = br.twists(u)
    o = br.blocks(3, name="o")
    prob = br.Problem()
    prob.add(marker, b=x[2], o=o[0], p=(0.0, 0.0, 0.1))
    prob.add(br.damping(u, weight=1e-3))
    prob.add(br.damping(o, weight=1e-3))
    return u, o, prob


def test_free_block_eliminated_early():
    u, o, prob = _free_block_problem()
    plan = br.plan(prob, br.order.eliminate(o) + br.order.tree(u))
    assert fronts_of(plan)[0] == (["o[0]"], ["x[body2]"], (3, 6, 7))
    assert plan.nnz_L == 24 + 7 + 7 + 1
    assert plan.report().widening["total_rides"] == 3


def test_free_block_eliminated_late_rides_the_tree():
    u, o, prob = _free_block_problem()
    plan = br.plan(prob, sum([br.order.tree(u), br.order.eliminate(o)]))
    assert [f[1] for f in fronts_of(plan)] == [["x[body1]", "o[0]"], ["x[body0]", "o[0]"], ["o[0]"], []]
    assert plan.nnz_L == 10 + 10 + 4 + 6
    rides = dict(plan.report().widening["widest"])
    assert rides["o[0]"] == 3


def test_report_dict_is_json_and_has_the_keys(g1):
    from newton_branch.apps.problems import ik_problem

    ik = ik_problem(g1)
    report = br.plan(ik.problem, br.order.tree(ik.u)).report()
    d = json.loads(json.dumps(report.as_dict()))
    for key in ("fronts", "classes", "depth", "max_separator", "nnz_L", "storage_bytes", "flops"):
        assert key in d
    assert d["fronts"] == 30 and d["nnz_L"] == 224 and d["flops"] > 0 and d["storage_bytes"] > 0
    text = str(report)
    assert "nnz(L)" in text and "224" in text and "(6; 0; 0)" in text


def test_storage_counts_fronts_slots_and_solution():
    _, u, _, prob = chain_problem((-1, 0, 1), (1, 1, 1), [2])
    plan = br.plan(prob, br.order.tree(u))
    words = plan.layout.words
    assert words["fronts"] == 3 * (1 + 6 + 36) - 42  # root front has no separator: 1 word
    assert words["rhs"] == 7 + 7 + 1
    assert words["slots"] == 6 * 6 + 6 + 3  # one reach slot (6-wide twist, 3 rows)
    assert words["solution"] == 3 + 3 * 6  # three tangents, three recovered twists
    assert plan.report().storage_bytes == 4 * sum(words.values())


def test_memory_budget_refuses_before_any_kernel():
    _, u, _, prob = chain_problem((-1, 0, 1), (1, 1, 1), [2], instances=1000)
    per = br.plan(prob, br.order.tree(u)).report().storage_bytes
    with pytest.raises(ValueError, match=r"per instance x 1000 instances = .* over the memory_budget of 1\.0 KiB"):
        br.plan(prob, br.order.tree(u), memory_budget="1 KiB")
    assert br.plan(prob, br.order.tree(u), memory_budget=per * 1000).report().fronts == 3
    with pytest.raises(ValueError, match="cannot read"):
        br.plan(prob, br.order.tree(u), memory_budget="lots")
