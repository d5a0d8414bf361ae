"""Schedules partition a plan's fronts into groups and launches; they change speed, not structure."""

from __future__ import annotations

import math

import pytest
from newton_branch.adapters.problems import ik_problem

import newton_branch as br


@pytest.mark.parametrize("order", ["tree", "dense"])
def test_g1_schedules(g1, order):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, getattr(br.order, order)(ik.u))
    n = len(plan.fronts)
    serial, levels, paths = br.Schedule.serial(plan), br.Schedule.levels(plan), br.Schedule.paths(plan)
    assert serial.n_launches == 1 and serial.groups == (tuple(range(n)),)
    assert len(levels.launches) == plan.depth and levels.n_launches == 2 * plan.depth
    assert len(paths.launches) <= math.ceil(math.log2(max(n, 2))) + 1
    for sched in (serial, levels, paths):
        position = {f: (li, k) for li, launch in enumerate(sched.launches) for g in launch for k, f in enumerate(sched.groups[g])}
        for f in plan.fronts:  # a front's children finish before it: in an earlier launch or earlier in its group
            if f.parent >= 0:
                assert position[f.index] < position[f.parent]


def test_paths_on_the_g1_tree_are_few(g1):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, br.order.tree(ik.u))
    paths = br.Schedule.paths(plan)
    # the heavy path runs pelvis - waist - torso - one arm; both legs and the other arm hang off it
    assert len(paths.launches) == 2 and len(paths.groups) == 4
    assert sorted(f for g in paths.groups for f in g) == list(range(30))


def test_schedule_validates_its_tables():
    with pytest.raises(ValueError, match="not contiguous"):
        br.Schedule("levels", "THREAD", 0, 2, ((0,), (1,)), ((1, 0),))
    with pytest.raises(ValueError, match="do not partition"):
        br.Schedule("levels", "THREAD", 0, 3, ((0,), (1,)), ((0, 1),))


def test_instance_blocks_lay_k_instances_over_the_widest_level(g1):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, br.order.tree(ik.u))
    widest = max(len(level) for level in plan.levels)
    levels = br.Schedule.levels(plan)
    blocks = br.Schedule.instance_blocks(plan)
    assert (blocks.kind, blocks.worker, blocks.n_launches, blocks.k) == ("instance_blocks", "LANES", 1, 32)
    assert blocks.groups == levels.groups and blocks.launches == levels.launches
    assert blocks.lanes_per_instance == widest and blocks.block_dim == 32 * widest
    assert br.Schedule.instance_blocks(plan, k=5).block_dim == 5 * widest
    assert levels.block_dim is None and "LANES" not in levels.describe()
    assert f"32 instances x {widest} lanes per block" in blocks.describe()
    with pytest.raises(ValueError, match=r"k=0; k \(instances per block\) must be a positive integer"):
        br.Schedule.instance_blocks(plan, k=0)
    with pytest.raises(ValueError, match=rf"k=1000 instances x {widest} lanes .* more than 1024; use k <= {1024 // widest}"):
        br.Schedule.instance_blocks(plan, k=1000)


def test_schedule_reports_what_it_launches_before_any_compile(g1):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, br.order.tree(ik.u))
    widest = max(len(level) for level in plan.levels)
    serial, levels, blocks = br.Schedule.serial(plan), br.Schedule.levels(plan), br.Schedule.instance_blocks(plan, k=8)
    r = serial.report()
    assert (r["launches_per_solve"], r["threads_per_instance"], r["block_dim"], r["instances_per_block"]) == (1, 1, 128, None)
    r = levels.report()
    assert (r["launches_per_solve"], r["threads_per_instance"], r["block_dim"]) == (2 * plan.depth, widest, 128)
    r = blocks.report()
    assert (r["worker"], r["launches_per_solve"], r["threads_per_instance"], r["instances_per_block"], r["block_dim"]) == (
        "LANES", 1, widest, 8, 8 * widest)
    assert blocks.report(cpu=True)["block_dim"] == 1
    assert all(s.report()["shared_memory_bytes_per_block"] == 0 and s.report()["storage"].startswith("global memory")
               for s in (serial, levels, blocks))
