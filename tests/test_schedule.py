"""Schedules partition a plan's fronts into groups and launches; they change speed, not structure."""

from __future__ import annotations

import itertools
import math

import pytest

import newton_branch as br
from newton_branch.apps.problems import ik_problem
from newton_branch.schedule import tile_layout


@pytest.mark.parametrize("order", ["tree", "dense"])
def test_g1_schedules(g1, order):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, getattr(br.order, order)(ik.u))
    n = len(plan.fronts)
    serial, levels, paths = br.Schedule.serial(plan), br.Schedule.levels(plan), br.Schedule.paths(plan)
    cooperative, fused = br.Schedule.cooperative(plan), br.Schedule.fused(plan)
    assert serial.n_launches == 1 and serial.groups == (tuple(range(n)),)
    assert len(levels.launches) == plan.depth and levels.n_launches == 2 * plan.depth
    assert len(paths.launches) <= math.ceil(math.log2(max(n, 2))) + 1
    assert cooperative.launches == levels.launches and sorted(cooperative.groups) == sorted(levels.groups)
    for sched in (serial, levels, paths, cooperative, fused):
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


def _children(plan):
    kids = {f.index: [] for f in plan.fronts}
    for f in plan.fronts:
        if f.parent >= 0:
            kids[f.parent].append(f.index)
    return kids


@pytest.mark.parametrize("order", ["tree", "chrono", "cyclic"])
def test_fused_walks_maximal_single_child_chains(g1, order):
    """Every group is a chain (each link the only child of the next), no chain can be extended
    (its bottom front has 0 or several children, its top's parent several), children's chains run
    in earlier launches, and one tile kernel serves every chain."""
    ik = ik_problem(g1, frames=None if order == "tree" else 8)
    o = br.order.tree(ik.u) if order == "tree" else br.order.frames(ik.u, time=order)
    plan = br.plan(ik.problem, o)
    fused = br.Schedule.fused(plan, block_dim=32)
    kids = _children(plan)
    launch_of = {g: li for li, launch in enumerate(fused.launches) for g in launch}
    chain_of = {f: g for g, chain in enumerate(fused.groups) for f in chain}
    for g, chain in enumerate(fused.groups):
        for below, above in itertools.pairwise(chain):
            assert kids[above] == [below]
        assert len(kids[chain[0]]) != 1
        top = plan.fronts[chain[-1]].parent
        assert top < 0 or len(kids[top]) > 1
        for c in kids[chain[0]]:
            assert launch_of[chain_of[c]] < launch_of[g]
    assert set(fused.tile_keys) == {"chains"}
    assert fused.n_launches == 3 * len(fused.launches)  # per launch: gather, the chains' tile launch, downward
    if order == "chrono":  # the chronological frames plan is one chain: one block per instance walks it
        assert len(fused.groups) == 1 and fused.n_launches == 3
    assert fused.block_dim == 32 and "32 threads per block" in fused.describe()


def test_cooperative_runs_one_tile_launch_per_class_and_level(g1):
    ik = ik_problem(g1)
    plan = br.plan(ik.problem, br.order.tree(ik.u))
    coop = br.Schedule.cooperative(plan)
    total = 0
    for launch in coop.launches:
        runs = coop.tile_runs(launch)
        keys = [key for key, _, _ in runs]
        assert len(keys) == len(set(keys))  # one launch per class of the level
        assert keys == sorted({(plan.fronts[coop.groups[g][0]].n_e, plan.fronts[coop.groups[g][0]].n_s) for g in launch})
        total += 2 + len(runs)
    assert coop.n_launches == total and coop.worker == "BLOCK" and coop.block_dim == 64
    r = coop.report()
    assert (r["instances_per_block"], r["threads_per_instance"], r["block_dim"]) == (1, 64 * coop.lanes_per_instance, 64)
    assert r["shared_memory_bytes_per_block"] == tile_layout(1, 6, 1 << 20).bytes == 208  # (1; 6): 43 + 7 words, aligned
    assert coop.report(cpu=True)["block_dim"] == 1
    with pytest.raises(ValueError, match=r"Schedule.cooperative: block_dim=0; threads per block must be an int in 1..1024"):
        br.Schedule.cooperative(plan, block_dim=0)
    with pytest.raises(ValueError, match=r"Schedule.fused: block_dim=2048"):
        br.Schedule.fused(plan, block_dim=2048)


def test_tile_layout_plain_split_and_refused():

    plain = tile_layout(35, 70, 48 * 1024)
    assert not plain.split and plain.bytes == 34304 + 432  # D | G | C (8575 words), then [h; c] (105), each 16-byte aligned
    split = tile_layout(35, 70, 16384)
    assert split.split and split.bytes <= 16384
    assert split.row_blocks[0] == (0, 19) and sum(r for _, r in split.row_blocks) == 70  # contiguous, covering C
    assert all(a + r == b for (a, r), (b, _) in zip(split.row_blocks, split.row_blocks[1:]))
    with pytest.raises(ValueError, match=r"front class \(35; 70\): .* more than the budget of 8192 B; use a THREAD or LANES schedule"):
        tile_layout(35, 70, 8192)
