"""Compiled solvers on the CPU against the float64 oracle: every plan x schedule, fresh random inputs.

Each case builds a problem with random poses, motion subspaces, joint coordinates and targets,
linearizes it with the generated kernels, and compares the step of every (plan, schedule) with the
oracle's dense solve of the same slots (damping coefficients taken from the term, not the solver).
Outputs are poisoned before every run; pivot flags must mark exactly the instances whose H is not
positive definite, and a second run on the same inputs must give bit-identical results (a moving
result is a race). ``NEWTON_BRANCH_TEST_DEVICE=cuda`` runs the same comparisons on a GPU.
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest
import warp as wp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import newton_branch as br
from newton_branch import oracle
from newton_branch.apps.problems import limit, reach, smooth
from newton_branch.schedule import TILE_KINDS, tile_layout

DEVICE = os.environ.get("NEWTON_BRANCH_TEST_DEVICE", "cpu")
SCHEDULES = ("serial", "levels", "paths", "instance_blocks")
VARIANTS = (("serial", False), ("serial", True), ("levels", False), ("paths", False),
            ("instance_blocks", False), ("instance_blocks", True), ("cooperative", False), ("cooperative", True),
            ("fused", False), ("fused", True))  # (schedule, specialize): all six schedules, every specialised variant
# NEWTON_BRANCH_TEST_SCHEDULES=cooperative,fused: only those schedules' variants (a compute-sanitizer run on the GPU)
_ONLY = os.environ.get("NEWTON_BRANCH_TEST_SCHEDULES")
VARIANTS = tuple(v for v in VARIANTS if not _ONLY or v[0] in _ONLY.split(","))
LANES_K = 2  # instances per block in the tests: several blocks, the last one partial at odd B


def schedule_of(plan, kind):
    if kind == "instance_blocks":
        return br.Schedule.instance_blocks(plan, k=LANES_K)
    return getattr(br.Schedule, kind)(plan)


def compile_variant(plan, kind, specialize, **options):
    return br.compile(plan, schedule_of(plan, kind), device=DEVICE, specialize=specialize, **options)


def random_robot_arrays(robot, B, T, rng, frame_change=False):
    n = robot.n_bodies
    lead = (B,) + ((T,) if T else ())
    pose = np.zeros(lead + (n, 7), np.float32)
    pose[..., :3] = rng.standard_normal(lead + (n, 3))
    quat = rng.standard_normal(lead + (n, 4))
    pose[..., 3:] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    S = rng.standard_normal(lead + (robot.n_dofs, 6)).astype(np.float32)
    q = rng.uniform(-1, 1, lead + (robot.n_dofs,)).astype(np.float32)
    arrays = {
        "pose": wp.array(pose, dtype=wp.transform, device=DEVICE),
        "S": wp.array(S, dtype=wp.spatial_vector, device=DEVICE),
        "q": wp.array(q, dtype=wp.float32, device=DEVICE),
    }
    if frame_change:
        X = np.eye(6, dtype=np.float32) + 0.2 * rng.standard_normal(lead + (n, 6, 6)).astype(np.float32)
        arrays["X"] = wp.array(X, dtype=wp.spatial_matrix, device=DEVICE)
    return arrays


def random_blocks(robot, B, T, rng, frame_change=False):
    """Tangents and twists of ``robot`` bound to fresh random state arrays: ``(u, x, arrays)``."""
    a = random_robot_arrays(robot, B, T, rng, frame_change)
    u = br.tangents(robot, instances=B, frames=T, q=a["q"])
    x = br.twists(u, pose=a["pose"], S=a["S"], X=a.get("X"))
    return u, x, a


def random_inertias(B, n, rng):
    """Random SPD 6x6 blocks, shape (B, n, 6, 6), float32."""
    A = rng.standard_normal((B, n, 6, 6))
    return (A @ A.transpose(0, 1, 3, 2) / 6 + np.eye(6)).astype(np.float32)


def build_problem(robot, B, T, rng, ees, damping=0.5, frame_change=False):
    u, x, a = random_blocks(robot, B, T, rng, frame_change)
    prob = br.Problem()
    lead = (B,) + ((T,) if T else ()) + (len(ees),)
    prob.add(reach, b=x[list(ees)], target=rng.standard_normal(lead + (3,)).astype(np.float32), offset=(0.05, -0.02, 0.1))
    prob.add(limit, d=u.dofs, lo=-0.3, hi=0.3, weight=2.0)
    if T:
        prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=4.0, weight=0.5)
    prob.add(br.damping(u, weight=damping))
    return prob, u, x, a


def oracle_steps(solver, u):
    """Per instance: the oracle's step as a (frames, n_dofs) array (None if H is not PD), cond(H), and
    the decrement g^T H^-1 g (None if H is not PD)."""
    sym = solver.symbolic  # the bound problem's block ids (the plan's may name another problem of its structure)
    robot = u.robot
    out, conds, decs = [], [], []
    for i in range(solver.B):
        d = oracle.of_solver(solver, i)
        conds.append(np.linalg.cond(d.H))
        if not d.is_positive_definite():
            out.append(None)
            decs.append(None)
            continue
        decs.append(float(d.g @ np.linalg.solve(d.H, d.g)))
        z = d.step()
        steps = np.zeros((u.n_frames, robot.n_dofs))
        for t in range(u.n_frames):
            for b in range(robot.n_bodies):
                if robot.dof_width[b]:
                    s0 = robot.dof_start[b]
                    steps[t, s0 : s0 + robot.dof_width[b]] = d.block(z, sym.block_id(u, b, t))
        out.append(steps)
    return out, conds, decs


def run_poisoned(solver, u, decrement=None):
    """Linearize and step with NaN-poisoned workspace and outputs; the step's dofs ``(B, frames, n_dofs)``
    (checked against ``Step.dof_words``), and ``Step.decrement`` into ``decrement`` if given."""
    solver.work.fill_(float("nan"))
    solver.flags.fill_(7)
    shape = (solver.B,) + ((u.frames,) if u.frames else ()) + (u.robot.n_dofs,)
    out = wp.full(shape, float("nan"), dtype=wp.float32, device=DEVICE)
    solver.linearize()
    step = solver.step()
    step.dofs(u, out=out)
    got = out.numpy().reshape(solver.B, u.n_frames, u.robot.n_dofs)
    work, table = step.dof_words(u)  # the same step read in place
    np.testing.assert_array_equal(work.numpy()[:, table.numpy()], got.reshape(solver.B, -1))
    if decrement is not None:
        step.decrement(out=decrement)
    return got


FLOAT32_EPS = float(np.finfo(np.float32).eps)


def assert_normwise(got, want, what: str, H, tol: float = 1e-4, cond: float | None = None):
    """``max|got - want| / max|want| < tol``: the oracle comparison's relative error (float32 solves
    lose about cond(H) * 6e-8 of that norm, so single elements near zero are not held to it). ``cond``
    (cond(H)) is computed from ``H`` when not given."""
    err = np.abs(np.asarray(got) - want).max() / max(np.abs(want).max(), 1e-12)
    cond = np.linalg.cond(H) if cond is None else cond
    assert err < tol, f"{what}: relative error {err:.3g} (tolerance {tol:.3g}, cond(H) {cond:.3g})"


def check_against_oracle(prob, u, a, damping, order, variants=VARIANTS, **options):
    """Every (schedule, specialize) of ``variants`` against the float64 oracle, each run twice on the
    same inputs (bit-identical: a moving result is a race); returns the compiled solvers."""
    plan = br.plan(prob, order)
    results, solvers = {}, {}
    for kind, specialize in variants:
        solver = solvers[kind, specialize] = compile_variant(plan, kind, specialize, **options)
        decrement = wp.full(solver.B, float("nan"), dtype=wp.float32, device=DEVICE)
        got = run_poisoned(solver, u, decrement)
        dec = decrement.numpy().copy()
        np.testing.assert_array_equal(run_poisoned(solver, u), got, err_msg=f"{kind} (specialize={specialize}): a second run differs")
        flags = solver.flags.numpy()
        assert set(np.unique(flags)) <= {0, 1}, "every pivot flag written"
        want, conds, want_decs = oracle_steps(solver, u)
        for i, w in enumerate(want):
            assert w is not None, f"oracle H not positive definite (cond {conds[i]:.3g})"
            assert np.all(np.isfinite(got[i])), f"{kind}: unwritten or non-finite output"
            assert_normwise(got[i], w, f"{order.describe()} / {kind} (specialize={specialize})", None, cond=conds[i])
            assert not flags[i].any()
            assert abs(dec[i] - want_decs[i]) <= 1e-4 * want_decs[i] + 1e-7, (  # g^T H^-1 g = |L^-1 g|^2
                f"{kind} (specialize={specialize}): decrement {dec[i]:.6g}, oracle {want_decs[i]:.6g}")
        results[kind, specialize] = got
    base = results[variants[0]]
    for key in variants[1:]:  # schedules and variants agree with each other to float32 rounding
        for i, cond in enumerate(conds):
            assert_normwise(results[key][i], base[i], f"{key} against {variants[0]}, instance {i}", None,
                            tol=1e-5 + FLOAT32_EPS * cond, cond=cond)
    return solvers


def _reachable(root, limit: int = 200000) -> list:
    """Every object reachable from ``root`` through references (not through modules, types or functions)."""
    import gc
    import types

    seen, out, todo = set(), [], [root]
    while todo and len(seen) < limit:
        obj = todo.pop()
        if id(obj) in seen or isinstance(obj, (type, types.ModuleType, types.FunctionType, types.BuiltinFunctionType)):
            continue
        seen.add(id(obj))
        out.append(obj)
        todo.extend(gc.get_referents(obj))
    return out


def test_a_plan_holds_no_arrays_and_compiles_against_any_problem_of_its_structure(rng):
    """The plan is symbolic: no array, block set or problem is reachable from it (it names its problem
    weakly). ``br.compile(plan, schedule, problem=)`` binds another problem of the same structure (its
    arrays, its tangents); one of another structure is refused, and without a live problem it says so."""
    import gc

    from newton_branch.plan import symbolic
    from newton_branch.problem.blocksets import BlockSet

    robot = br.Articulation(parent=(-1, 0, 1, 1), dof_width=(3, 1, 2, 1))
    prob_a, u_a, _, _ = build_problem(robot, 3, None, rng, [2, 3])
    prob_b, u_b, _, _ = build_problem(robot, 3, None, rng, [2, 3])
    plan = br.plan(prob_a, br.order.tree(u_a))
    plan.report()
    held = _reachable(plan)
    assert not [o for o in held if isinstance(o, (wp.array, np.ndarray, BlockSet, br.Problem))]
    assert plan.problem is prob_a and symbolic.of(prob_b).structure_hash() == plan.symbolic.structure_hash()
    schedule = br.Schedule.levels(plan)
    solver_b = br.compile(plan, schedule, device=DEVICE, problem=prob_b)
    solver_a = br.compile(plan, schedule, device=DEVICE)
    assert solver_b.tangents is u_b and solver_a.tangents is u_a and solver_b.problem is prob_b
    for solver, u in ((solver_a, u_a), (solver_b, u_b)):
        got = run_poisoned(solver, u)
        want, conds, _ = oracle_steps(solver, u)
        for i in range(solver.B):
            assert_normwise(got[i], want[i], f"instance {i}", None, cond=conds[i])
    assert not np.allclose(run_poisoned(solver_a, u_a), run_poisoned(solver_b, u_b))  # each its own arrays
    with pytest.raises(ValueError, match="Step.dofs: pass the tangent set"):
        solver_b.step().dofs(u_a)
    prob_c, _, _, _ = build_problem(robot, 3, None, rng, [1, 3])
    with pytest.raises(ValueError, match="problem= has another structure than the plan"):
        br.compile(plan, schedule, device=DEVICE, problem=prob_c)
    del prob_a, solver_a, u_a
    gc.collect()
    assert plan.problem is None
    with pytest.raises(ValueError, match="this plan's problem is no longer alive"):
        br.compile(plan, schedule, device=DEVICE)


@st.composite
def trees(draw):
    n = draw(st.integers(1, 7))
    parent = [-1] + [draw(st.integers(-1, b - 1)) for b in range(1, n)]
    width = [draw(st.sampled_from([6, 1, 0])) if parent[b] < 0 else draw(st.sampled_from([1, 1, 2, 0, 3])) for b in range(n)]
    if sum(width) == 0:
        width[0] = 1
    frames = draw(st.sampled_from([None, None, 2, 3]))
    ees = draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=3, unique=True))
    order = draw(st.sampled_from(["tree", "dense"] + (["chrono", "cyclic"] if frames else [])))
    return parent, width, frames, ees, order, draw(st.booleans()), draw(st.integers(0, 2**31 - 1))


@pytest.mark.slow
@settings(max_examples=int(os.environ.get("NEWTON_BRANCH_TEST_EXAMPLES", "25")), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(trees())
def test_random_trees_every_plan_and_schedule(case):
    parent, width, frames, ees, order_name, frame_change, seed = case
    rng = np.random.default_rng(seed)
    robot = br.Articulation(parent=tuple(parent), dof_width=tuple(width))
    prob, u, x, a = build_problem(robot, 2, frames, rng, ees, frame_change=frame_change)
    order = {"tree": br.order.tree, "dense": br.order.dense,
             "chrono": lambda v: br.order.frames(v, time="chrono"), "cyclic": lambda v: br.order.frames(v, time="cyclic")}[order_name](u)
    check_against_oracle(prob, u, a, 0.5, order)


# The plan-specialised serial kernels of the larger robots hold every front in one thread: a CUDA context
# reserves their local memory for every resident thread of the GPU, so worker processes launching them
# side by side ran the GPU out of memory (H200, 12 workers). One xdist group runs them in one worker.
LARGE_SPECIALISED = pytest.mark.xdist_group("large-specialised-kernels")


@LARGE_SPECIALISED
@pytest.mark.parametrize("order", ["tree", "dense"])
def test_g1_every_schedule(g1, order, rng):
    ees = [g1.body_index(n) for n in ("left_wrist_yaw_link", "right_wrist_yaw_link", "left_ankle_roll_link", "right_ankle_roll_link")]
    prob, u, x, a = build_problem(g1, 3, None, rng, ees)
    check_against_oracle(prob, u, a, 0.5, getattr(br.order, order)(u))


TILE_VARIANTS = tuple(v for v in VARIANTS if v[0] in TILE_KINDS)


@pytest.mark.parametrize("row_gather_below", [0, 10**9])
def test_tile_gather_per_front_and_per_row_match_the_oracle(row_gather_below, rng, monkeypatch):
    """The tile schedules' gather a thread per front (``ROW_GATHER_BELOW = 0``) or per front row (any
    size): twist sources chained through frame changes and subspaces, on the tree and frames plans (the
    table-driven tile kernels: the plan-specialised ones share the gather)."""
    from newton_branch.runtime.drivers import block as block_driver

    monkeypatch.setattr(block_driver, "ROW_GATHER_BELOW", row_gather_below)
    assert block_driver.gather_rows(4, 3, 2, 9) == (9 if row_gather_below else 0)
    robot = br.Articulation(parent=(-1, 0, 1, 1, 3), dof_width=(6, 1, 2, 1, 3))
    prob, u, x, a = build_problem(robot, 3, 4, rng, [2, 4], frame_change=True)
    for order in (br.order.tree(u), br.order.frames(u, time="cyclic")):
        check_against_oracle(prob, u, a, 0.5, order, variants=(("serial", False), ("cooperative", False), ("fused", False)))


@pytest.mark.parametrize("time", ["chrono", "cyclic"])
def test_split_factors_match_the_oracle_within_the_budget(time, rng):
    """A shared-memory budget below a class's plain tile factor makes it a split factor (L, Z first,
    then the Schur update over row blocks of C): same solution, and the compiled kernels need no more
    shared memory per block than the budget (Warp's own count)."""
    robot = br.Articulation(parent=(-1, 0, 1, 1, 3), dof_width=(6, 1, 2, 1, 3))
    prob, u, x, a = build_problem(robot, 3, 4, rng, [2, 4])
    order = br.order.frames(u, time=time)
    widest = max((f.n_e, f.n_s) for f in br.plan(prob, order).fronts if f.n_s)
    budget = tile_layout(*widest, 10**9).bytes - 16  # the widest class no longer fits plain
    lay = tile_layout(*widest, budget)
    assert lay.split and lay.bytes <= budget
    solvers = check_against_oracle(prob, u, a, 0.5, order, variants=(("serial", False),) + TILE_VARIANTS, shared_memory_budget=budget)
    for (kind, _), solver in solvers.items():
        if kind in TILE_KINDS:
            r = solver.report()
            assert f"({widest[0]}; {widest[1]})" in r["split_classes"], (kind, r["split_classes"])
            assert r["shared_memory_bytes_per_block_compiled"] == r["shared_memory_bytes_per_block"] <= budget


def test_split_factor_with_several_row_blocks(rng):
    """The cyclic frames plan's (13; 26) class at the smallest budget that holds its split factor:
    the Schur update runs over four row blocks of C."""
    robot = br.Articulation(parent=(-1, 0, 1, 1, 3), dof_width=(6, 1, 2, 1, 3))
    prob, u, x, a = build_problem(robot, 3, 4, rng, [2, 4])
    assert tile_layout(13, 26, 2192).row_blocks == ((0, 8), (8, 8), (16, 8), (24, 2))
    check_against_oracle(prob, u, a, 0.5, br.order.frames(u, time="cyclic"), variants=(("serial", False),) + TILE_VARIANTS,
                         shared_memory_budget=2192)


def test_g1_trajectory_cyclic_front_as_a_split_factor(g1, rng):
    """The G1 trajectory's widest cyclic front, (35; 70), compiled as a split factor under a 16 KiB
    budget (its plain tile factor needs 34736 B): 15136 B per block, and the oracle's solution."""
    ees = [g1.body_index(n) for n in ("left_wrist_yaw_link", "right_wrist_yaw_link")]
    prob, u, x, a = build_problem(g1, 2, 4, rng, ees)
    assert tile_layout(35, 70, 10**9).bytes == 34736
    solvers = check_against_oracle(prob, u, a, 0.5, br.order.frames(u, time="cyclic"),
                                   variants=(("serial", False), ("fused", False)), shared_memory_budget=16384)
    r = solvers["fused", False].report()
    assert r["split_classes"] == ["(35; 70)"] and r["shared_memory_bytes_per_block_compiled"] == 15136


def test_tile_schedules_refuse_a_budget_nothing_fits():
    rng = np.random.default_rng(2)
    robot = br.Articulation(parent=(-1, 0, 1, 1, 3), dof_width=(6, 1, 2, 1, 3))
    prob, u, x, a = build_problem(robot, 2, 4, rng, [2, 4])
    plan = br.plan(prob, br.order.frames(u, time="cyclic"))
    with pytest.raises(ValueError, match=r"front class \(13; 26\): its tile factor needs 4896 B .* split factor 2192 B, more than the budget of 2000 B"):
        br.compile(plan, br.Schedule.cooperative(plan), device=DEVICE, shared_memory_budget=2000)
    if DEVICE == "cpu":  # Warp's CPU arena: beyond it the process would die
        with pytest.raises(ValueError, match=r"shared_memory_budget=300000 B is more than cpu allows per block \(262144 B\)"):
            br.compile(plan, br.Schedule.fused(plan), device=DEVICE, shared_memory_budget=300000)
    with pytest.raises(ValueError, match="shared_memory_budget must be a positive int"):
        br.compile(plan, br.Schedule.fused(plan), device=DEVICE, shared_memory_budget=0)


def test_pivot_flags_mark_exactly_the_singular_instances():
    rng = np.random.default_rng(5)
    robot = br.Articulation(parent=(-1, 0, 1), dof_width=(1, 1, 1))
    u, x, a = random_blocks(robot, 3, None, rng)
    prob = br.Problem()
    prob.add(reach, b=x[1], target=np.zeros(3, np.float32), offset=(0.0, 0.0, 0.0))
    lam = np.array([1.0, 0.0, 0.5], np.float32)  # instance 1: body 2 has nothing at all
    prob.add(br.damping(u, weight=br.per_instance(lam)))
    plan = br.plan(prob, br.order.tree(u))
    for kind, specialize in VARIANTS:
        solver = compile_variant(plan, kind, specialize)
        run_poisoned(solver, u)
        want, *_ = oracle_steps(solver, u)
        flags = solver.failed()
        assert [w is None for w in want] == [False, True, False]
        assert flags.any(axis=1).tolist() == [False, True, False]
        assert flags[1, 0]  # the front of u[body2] is the first in postorder


@pytest.mark.parametrize("kind,specialize", [("levels", False), ("serial", True)])
def test_capture_and_replay_on_cpu(kind, specialize):
    rng = np.random.default_rng(9)
    robot = br.Articulation(parent=(-1, 0, 0, 2), dof_width=(6, 1, 1, 2))
    prob, u, x, a = build_problem(robot, 4, None, rng, [1, 3])
    plan = br.plan(prob, br.order.tree(u))
    solver = compile_variant(plan, kind, specialize)
    out = wp.zeros((4, robot.n_dofs), dtype=wp.float32, device=DEVICE)
    solver.linearize()
    eager = solver.step().dofs(u, out=out).numpy().copy()
    with wp.ScopedCapture(device=DEVICE) as capture:
        solver.linearize()
        solver.step().dofs(u, out=out)
    out.fill_(float("nan"))
    solver.work.fill_(float("nan"))
    wp.capture_launch(capture.graph)
    np.testing.assert_array_equal(out.numpy(), eager)


def test_report_states_the_schedule_before_any_launch():
    """Launches per solve, threads per instance, block size, shared memory and storage, from the
    schedule alone (no kernel has run): serial one launch and one thread, levels two launches per level
    and as many threads as its widest level."""
    rng = np.random.default_rng(3)
    robot = br.Articulation(parent=(-1, 0, 0, 1, 1), dof_width=(1, 1, 1, 1, 1))
    prob, u, x, a = build_problem(robot, 2, None, rng, [2, 3, 4])
    plan = br.plan(prob, br.order.tree(u))
    widest = max(len(level) for level in plan.levels)
    assert widest > 1
    classes = [len({(plan.fronts[f].n_e, plan.fronts[f].n_s) for f in level}) for level in plan.levels]
    tiles = sum(2 + c for c in classes)  # per level: a gather, a tile launch per (n_e, n_s), a downward launch
    cases = (("serial", 1, 1), ("levels", 2 * len(plan.levels), widest), ("instance_blocks", 1, widest), ("cooperative", tiles, widest))
    cpu = wp.get_device(DEVICE).is_cpu
    for kind, launches, threads in cases:
        solver = compile_variant(plan, kind, False)
        r = solver.report()
        if kind == "cooperative" and not cpu:  # on CUDA each front's block runs schedule.threads threads
            threads *= solver.schedule.threads
        assert (r["launches_per_solve"], r["threads_per_instance"]) == (launches, threads), kind
        if kind == "cooperative":  # the widest class's D | G | C and [h; c], 16-byte aligned
            n_e, n_s = max((f.n_e, f.n_s) for f in plan.fronts)
            assert r["shared_memory_bytes_per_block"] == tile_layout(n_e, n_s, 10**9).bytes == r["shared_memory_bytes_per_block_compiled"]
            assert r["split_classes"] == [] and r["instances_per_block"] == 1
            continue
        assert r["shared_memory_bytes_per_block"] == 0
        assert r["instances_per_block"] == (LANES_K if kind == "instance_blocks" else None)
        if cpu:
            assert r["block_dim"] == 1  # the CPU runs one thread per block (LANES: one task per block, lanes in order)
        elif kind == "instance_blocks":
            assert r["block_dim"] == LANES_K * widest
        assert r["storage"].startswith("global memory, instance-minor")


def test_compile_refuses_bad_input():
    rng = np.random.default_rng(1)
    robot = br.Articulation(parent=(-1, 0), dof_width=(1, 1))
    prob, u, x, a = build_problem(robot, 2, None, rng, [1])
    plan = br.plan(prob, br.order.tree(u))
    other = br.plan(prob, br.order.dense(u))
    with pytest.raises(NotImplementedError, match="specialize=True is available for the serial, instance_blocks, cooperative, fused schedules; the 'levels'"):
        br.compile(plan, br.Schedule.levels(plan), device=DEVICE, specialize=True)
    with pytest.raises(ValueError, match="the serial schedule names fronts of another plan"):
        br.compile(plan, br.Schedule.serial(other), device=DEVICE)
    big = br.tangents(robot, instances=10**9)
    bx = br.twists(big)
    huge = br.Problem()
    huge.add(br.damping(big))
    huge.add(br.quadratic(bx, np.eye(6, dtype=np.float32)))
    hp = br.plan(huge, br.order.tree(big))
    with pytest.raises(ValueError, match=r"the workspace needs .* per instance x 1000000000\) but " + re.escape(str(wp.get_device(DEVICE))) + " has"):
        br.compile(hp, br.Schedule.serial(hp), device=DEVICE)


@pytest.mark.parametrize("order", ["tree", "dense"])
def test_inertia_problem_with_by_reference_coefficients(order, rng):
    """A quadratic on the twists (an inertia-like problem) plus per-dof damping arrays, read by reference."""
    robot = br.Articulation(parent=(-1, 0, 1, 0), dof_width=(6, 1, 3, 1))
    B = 3
    u, x, a = random_blocks(robot, B, None, rng)
    M = wp.array(random_inertias(B, robot.n_bodies, rng), dtype=wp.spatial_matrix, device=DEVICE)
    lam = wp.array(rng.uniform(0.1, 1.0, (B, robot.n_dofs)).astype(np.float32), dtype=wp.float32, device=DEVICE)
    prob = br.Problem()
    prob.add(br.quadratic(x, M))
    prob.add(br.damping(u, weight=lam))
    prob.add(reach, b=x[2], target=np.zeros(3, np.float32), offset=(0.0, 0.1, 0.0))
    check_against_oracle(prob, u, a, None, getattr(br.order, order)(u))
    # by reference: change the coefficients, no recompilation, the next factorization sees them
    plan = br.plan(prob, getattr(br.order, order)(u))
    solver = br.compile(plan, br.Schedule.serial(plan), device=DEVICE)
    first = run_poisoned(solver, u).copy()
    lam.assign(lam.numpy() * 4.0)
    second = run_poisoned(solver, u)
    want, *_ = oracle_steps(solver, u)
    assert not np.allclose(first, second)
    np.testing.assert_allclose(second[:, 0], np.stack(want)[:, 0], rtol=1e-4, atol=1e-5)


@pytest.mark.slow
@LARGE_SPECIALISED
@pytest.mark.parametrize("name", ["ur10", "fr3", "allegro", "anymal", "g1_hands", "h1"])
def test_paper_robots_every_plan_and_schedule(name, rng):
    from conftest import robot as shipped_robot

    from newton_branch.apps.problems import default_end_effectors

    robot = shipped_robot(name)
    prob, u, x, a = build_problem(robot, 2, None, rng, list(default_end_effectors(robot))[:4])
    for order in ("tree", "dense"):
        check_against_oracle(prob, u, a, None, getattr(br.order, order)(u))


@pytest.mark.parametrize("order", ["tree", "dense"])
def test_solve_adds_the_response_right_hand_side(order, rng):
    """solve(rhs=v, on=x) reuses the factorization: z = -H^-1 (g + A^T v), A the twists' Jacobian."""
    robot = br.Articulation(parent=(-1, 0, 1, 1), dof_width=(6, 1, 2, 1))
    B = 2
    u, x, a = random_blocks(robot, B, None, rng)
    M = random_inertias(B, robot.n_bodies, rng)
    prob = br.Problem()
    prob.add(br.quadratic(x, M))
    prob.add(br.damping(u, weight=0.1))
    prob.add(reach, b=x[[2, 3]], target=np.zeros(3, np.float32), offset=(0.0, 0.1, 0.0))
    plan = br.plan(prob, getattr(br.order, order)(u))
    v_np = rng.standard_normal((B, robot.n_bodies, 6)).astype(np.float32)
    v = wp.array(v_np, dtype=wp.spatial_vector, device=DEVICE)
    sym = plan.symbolic
    for kind, specialize in VARIANTS:
        solver = compile_variant(plan, kind, specialize)
        solver.linearize()
        solver.factor()
        out = wp.full((B, robot.n_dofs), float("nan"), dtype=wp.float32, device=DEVICE)
        got = solver.solve(rhs=v, on=x).dofs(u, out=out).numpy()
        for i in range(B):
            d = oracle.of_solver(solver, i)
            Atv = sum(d.twist_jacobian[sym.block_id(x, b, 0)].T @ v_np[i, b] for b in range(robot.n_bodies))
            z = -np.linalg.solve(d.H, d.g + Atv)
            want = np.concatenate([d.block(z, sym.block_id(u, b, 0)) for b in range(robot.n_bodies)])
            assert_normwise(got[i], want, f"{kind} (specialize={specialize}) instance {i}", d.H)
    with pytest.raises(ValueError, match=r"o\[0\] is not in this problem"):
        solver.solve(rhs=wp.zeros(B * 2, dtype=wp.float32, device=DEVICE), on=br.blocks(2, instances=B))
    with pytest.raises(NotImplementedError, match="on=u.dofs is not supported"):
        solver.solve(rhs=v, on=u.dofs)
    with pytest.raises(ValueError, match=r"columns=2; this solver was compiled for 1..1 columns"):
        solver.solve(rhs=v, on=x, columns=2)


@pytest.mark.parametrize("order,rhs_tile,row_gather_below", [("tree", 1, None), ("dense", 1, None), ("tree", 2, None),
                                                              ("dense", 3, None), ("tree", 2, 0)])
def test_multi_column_solves_and_step_twists(order, rhs_tile, row_gather_below, rng, monkeypatch):
    """solve(columns=k) gives each column's -H^-1 (g + A^T v_c); Step.twists(x) gives A z of the step.
    With ``rhs_tile`` columns per sweep (tiles of 2 + 1 columns, or all 3 at once) every variant that
    takes column tiles gives the same, keeping each sweep's solutions in one launch (the plan-specialised
    serial resolve kernel too: a thread per column); the plan-specialised instance-blocks kernels refuse.
    ``row_gather_below=0``: the tile schedules' gather a thread per front (the default here: per front row).
    ``solve(..., factor=True)`` from a poisoned workspace gives the same as ``step()`` then ``solve()``."""
    from newton_branch.runtime import rows as row_kernels
    from newton_branch.runtime.drivers import block as block_driver

    if row_gather_below is not None:
        monkeypatch.setattr(block_driver, "ROW_GATHER_BELOW", row_gather_below)

    launches = []
    launch = wp.launch
    monkeypatch.setattr(wp, "launch", lambda kernel, *a, **k: (launches.append(kernel), launch(kernel, *a, **k))[1])
    robot = br.Articulation(parent=(-1, 0, 1, 0), dof_width=(6, 1, 2, 1))
    B, K = 2, 3
    u, x, a = random_blocks(robot, B, None, rng)
    prob = br.Problem()
    prob.add(br.quadratic(x, random_inertias(B, robot.n_bodies, rng)))
    prob.add(br.damping(u, weight=0.1))
    prob.add(reach, b=x[[2, 3]], target=np.zeros(3, np.float32), offset=(0.0, 0.1, 0.0))
    plan = br.plan(prob, getattr(br.order, order)(u))
    sym = plan.symbolic
    v_np = rng.standard_normal((B, K, robot.n_bodies, 6)).astype(np.float32)
    v = wp.array(v_np.reshape(B, K * robot.n_bodies, 6), dtype=wp.spatial_vector, device=DEVICE)
    for kind, specialize in VARIANTS:
        if rhs_tile > 1 and specialize and kind == "instance_blocks":
            with pytest.raises(NotImplementedError, match=f"rhs_tile={rhs_tile} with the plan-specialised {kind} kernels"):
                compile_variant(plan, kind, specialize, columns=K, rhs_tile=rhs_tile)
            continue
        solver = compile_variant(plan, kind, specialize, columns=K, rhs_tile=rhs_tile)
        assert solver.report()["rhs_tile"] == rhs_tile
        solver.work.fill_(float("nan"))
        solver.linearize()
        tw = wp.full((B, robot.n_bodies), wp.spatial_vector(*([float("nan")] * 6)), dtype=wp.spatial_vector, device=DEVICE)
        step = solver.step()
        step.twists(x, out=tw)
        out = wp.full((B, K, robot.n_dofs), float("nan"), dtype=wp.float32, device=DEVICE)
        launches.clear()
        result = solver.solve(rhs=v, on=x, columns=K)
        sweeps = K if solver.driver.one_column else -(-K // rhs_tile)
        assert launches.count(row_kernels.copy_solutions) == sweeps, f"{kind}: {sweeps} sweeps, one copy launch each"
        got = result.dofs(u, out=out).numpy().copy()
        wants = {}
        for i in range(B):
            d = oracle.of_solver(solver, i)
            z = d.step()
            for b in range(robot.n_bodies):
                want_x = d.twist_jacobian[sym.block_id(x, b, 0)] @ z
                assert_normwise(tw.numpy()[i, b], want_x, f"{kind} twist {b}", d.H)
            for c in range(K):
                Atv = sum(d.twist_jacobian[sym.block_id(x, b, 0)].T @ v_np[i, c, b] for b in range(robot.n_bodies))
                zc = -np.linalg.solve(d.H, d.g + Atv)
                want = np.concatenate([d.block(zc, sym.block_id(u, b, 0)) for b in range(robot.n_bodies)])
                assert_normwise(got[i, c], want, f"{kind} column {c}", d.H)
                wants[i, c] = want, d.H
        # factor=True: factored inside the first sweep (or by factor() first), from a poisoned workspace
        solver.work.fill_(float("nan"))
        solver.linearize()
        again = solver.solve(rhs=v, on=x, columns=K, factor=True).dofs(u, out=out).numpy()
        for (i, c), (want, H) in wants.items():
            assert_normwise(again[i, c], want, f"{kind} column {c}, factor=True", H)
    with pytest.raises(NotImplementedError, match="one right-hand side"):
        solver.solve(rhs=v, on=x, columns=K).decrement()
    with pytest.raises(ValueError, match="out must be a float32"):
        solver.step().decrement(out=wp.zeros(B + 1, dtype=wp.float32, device=DEVICE))
    with pytest.raises(ValueError, match="columns must be a positive int"):
        br.compile(plan, br.Schedule.serial(plan), device=DEVICE, columns=0)
    with pytest.raises(ValueError, match=r"rhs_tile=4; columns per right-hand-side tile must be an int in 1..columns \(3\)"):
        br.compile(plan, br.Schedule.levels(plan), device=DEVICE, columns=K, rhs_tile=4)


def test_report_states_cold_and_warm_module_loads(tmp_path, monkeypatch, rng):
    """A module built for the first time reports compiled (cold); the same plan again loads warm."""
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))
    robot = br.Articulation(parent=tuple(range(-1, 8)), dof_width=(2,) * 9)  # a plan no other test builds
    prob, u, x, a = build_problem(robot, 2, None, rng, [8])
    plan = br.plan(prob, br.order.tree(u))
    cold = compile_variant(plan, "serial", True).report()
    special = [m for m in cold["module_loads"] if m["module"].startswith("nb_serial_")]
    assert len(special) == 1 and special[0]["compiled"], cold["module_loads"]
    assert cold["modules_compiled"] >= 1 and cold["load_seconds"] > 0
    warm = compile_variant(plan, "serial", True).report()
    assert warm["modules_compiled"] == 0 and warm["modules_cached"] == len(warm["module_loads"])
    assert warm["specialized"] and "step_kernel" in warm["kernels"]


def test_vec4_arrays_bind_by_reference_to_quat_arguments(rng):
    """Newton stores quaternion targets as vec4: they bind to a wp.quat argument by reference."""
    from newton_branch.apps.problems import orient

    robot = br.Articulation(parent=(-1, 0, 1), dof_width=(1, 2, 1))
    u, x, a = random_blocks(robot, 2, None, rng)
    q = rng.standard_normal((2, 1, 4)).astype(np.float32)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    steps = []
    for dtype in (wp.vec4, wp.quat):
        target = wp.array(q, dtype=dtype, device=DEVICE)
        prob = br.Problem()
        prob.add(orient, b=x[[2]], target=target, offset=(0.0, 0.0, 0.0, 1.0))
        prob.add(br.damping(u, weight=0.1))
        plan = br.plan(prob, br.order.tree(u))
        solver = br.compile(plan, br.Schedule.serial(plan), device=DEVICE)
        solver.linearize()
        first = solver.step().dofs(u).numpy().copy()
        target.assign(np.roll(q, 1, axis=0))  # by reference: the next linearization reads the new targets
        solver.linearize()
        steps.append((first, solver.step().dofs(u).numpy().copy()))
    assert not np.allclose(steps[0][0], steps[0][1])
    np.testing.assert_array_equal(steps[0][0], steps[1][0])
    np.testing.assert_array_equal(steps[0][1], steps[1][1])


@pytest.mark.skipif(DEVICE != "cpu", reason="Warp's cooperative CPU blocks (fibers)")
@pytest.mark.parametrize("specialize", [False, True])
def test_instance_blocks_barrier_program_on_cpu_fibers(specialize, monkeypatch):
    """The CUDA driver of instance blocks (a block barrier after every level), run on the CPU as
    cooperative blocks (``wp.config.enable_cpu_blocks``: one fiber per lane, switched at each
    barrier), gives the sequential driver's step bit for bit; run as independent threads (no
    cooperative block, so the barriers wait for nobody) it does not: the barriers carry the order."""
    rng = np.random.default_rng(4)
    robot = br.Articulation(parent=(-1, 0, 0, 1, 1, 2), dof_width=(1, 1, 1, 2, 1, 1))
    B = 5
    prob, u, x, a = build_problem(robot, B, None, rng, [3, 4, 5])
    plan = br.plan(prob, br.order.tree(u))
    sched = br.Schedule.instance_blocks(plan, k=LANES_K)
    solver = br.compile(plan, sched, device=DEVICE, specialize=specialize)
    want = run_poisoned(solver, u)

    def barrier_program(fibers: bool):
        monkeypatch.setattr(wp.config, "enable_cpu_blocks", fibers)
        solver.work.fill_(float("nan"))
        solver.linearize()
        solver.driver.cooperative = True  # the CUDA driver
        out = wp.full((B, robot.n_dofs), float("nan"), dtype=wp.float32, device=DEVICE)
        try:
            return solver.step().dofs(u, out=out).numpy().reshape(want.shape)
        finally:
            solver.driver.cooperative = None

    np.testing.assert_array_equal(barrier_program(fibers=True), want)
    unordered = barrier_program(fibers=False)
    assert not np.array_equal(unordered, want, equal_nan=True)


def inertia_problem(robot, B, T, rng, smoothing=False):
    """The contact-response problem of Fig. 2c: a quadratic on the twists (inertias, by reference) and
    per-dof damping (armature) on the tangents; with ``smoothing`` a temporal residual over frames."""
    u, x, _ = random_blocks(robot, B, T, rng)
    lead = (B,) + ((T,) if T else ())
    M = random_inertias(B, (T or 1) * robot.n_bodies, rng).reshape(lead + (robot.n_bodies, 6, 6))
    prob = br.Problem()
    prob.add(br.quadratic(x, wp.array(M, dtype=wp.spatial_matrix, device=DEVICE)))
    prob.add(br.damping(u, weight=wp.array(rng.uniform(0.1, 1.0, lead + (robot.n_dofs,)).astype(np.float32), device=DEVICE)))
    if smoothing:
        prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=4.0, weight=0.5)
    return prob, u, x


def random_dof_rows(B, K, R, rng):
    """Per instance ``K`` distinct rows of ``R`` and ``active`` counts with 0 and ``K`` among them; the
    rows of inactive columns hold -1 or out-of-range sentinels (never to be read)."""
    rows = np.stack([rng.permutation(R)[:K] for _ in range(B)]).astype(np.int32)
    active = rng.integers(0, K + 1, B).astype(np.int32)
    active[:2] = (0, K)
    rng.shuffle(active)
    for i in range(B):
        rows[i, active[i]:] = rng.choice([-1, R, R + 1000, -(2**31)], K - active[i])
    return rows, active


def dof_coordinates(d, sym, u):
    """Oracle coordinate of every (frame, dof) of ``u``, frame-major (as ``Step.dofs``)."""
    robot = u.robot
    return np.array([d.offset[sym.block_id(u, robot.dof_body[k][0], t)] + robot.dof_body[k][1]
                     for t in range(u.n_frames) for k in range(robot.n_dofs)])


def check_dof_rows_solve(solver, u, J, rows, active, Y, y_scale=1.0):
    """``Y`` (NaN-poisoned before the solve) against the oracle: the rows of active columns hold
    ``y_scale * H^-1 J_c^T`` (``- y_scale * H^-1 g`` with residual terms), every other row is untouched."""
    sym = solver.plan.symbolic
    got = Y.numpy()
    for i in range(solver.B):
        d = oracle.of_solver(solver, i)
        at = dof_coordinates(d, sym, u)
        written = set()
        for c in range(active[i]):
            v = np.zeros(len(d.g))
            v[at] = J[i, rows[i, c]]
            want = y_scale * np.linalg.solve(d.H, v - d.g)[at]  # -H^-1 (g + v) for v = -J^T
            r = rows[i, c]
            assert np.all(np.isfinite(got[i, r])), f"instance {i} column {c}: row {r} unwritten"
            assert_normwise(got[i, r], want, f"instance {i} column {c} (row {r})", d.H)
            written.add(r)
        untouched = [r for r in range(got.shape[1]) if r not in written]
        assert np.isnan(got[i, untouched]).all(), f"instance {i}: rows {untouched} of inactive columns were written"


@pytest.mark.parametrize("kind,specialize", VARIANTS)
def test_dofs_only_solves_through_dof_rows(kind, specialize, rng):
    """Fig. 2c: ``solve(rhs=DofRows(J, rows, scale=-1), on=u, dofs=DofRows(Y, rows), active_columns=n)``
    on a resolve=False solver of the dense plan writes ``Y = H^-1 J^T`` into the caller's rows of the
    active columns only, reading the caller's arrays by reference; the twists are not recovered."""
    robot = br.Articulation(parent=(-1, 0, 1, 0), dof_width=(6, 1, 3, 1))
    B, K, R, n = 5, 4, 7, robot.n_dofs
    prob, u, x = inertia_problem(robot, B, None, rng)
    plan = br.plan(prob, br.order.dense(u))
    # column tiles of 3 + 1 where the kernels take them (the specialised instance-blocks ones sweep one column)
    rhs_tile = 1 if specialize and kind == "instance_blocks" else 3
    solver = compile_variant(plan, kind, specialize, columns=K, resolve=False, rhs_tile=rhs_tile)
    assert solver.report()["resolve"] is False and not solver.tables.front_rec.numpy().any()
    solver.work.fill_(float("nan"))
    solver.factor()
    J = wp.array(rng.standard_normal((B, R, n)).astype(np.float32), device=DEVICE)
    rows_np, active_np = random_dof_rows(B, K, R, rng)
    rows, active = wp.array(rows_np, device=DEVICE), wp.array(active_np, device=DEVICE)
    Y = wp.full((B, R, n), float("nan"), dtype=wp.float32, device=DEVICE)
    rhs, dofs = br.DofRows(J, rows, scale=-1.0), br.DofRows(Y, rows)
    step = solver.solve(rhs=rhs, on=u, dofs=dofs, active_columns=active)
    check_dof_rows_solve(solver, u, J.numpy(), rows_np, active_np, Y)
    # the Step is the multi-column solve's: the active columns read what was written, the others z = 0
    z = step.dofs(u, out=wp.full((B, K, n), float("nan"), dtype=wp.float32, device=DEVICE)).numpy()
    for i in range(B):
        np.testing.assert_array_equal(z[i, : active_np[i]], Y.numpy()[i, rows_np[i, : active_np[i]]])
        np.testing.assert_array_equal(z[i, active_np[i]:], 0.0)
    twist_words = [w for w in solver.rows.twists_table.numpy() if w >= 0]
    assert np.isnan(solver.work.numpy()[:, twist_words]).all(), "resolve=False: no twist recovered"
    with pytest.raises(NotImplementedError, match="compiled with resolve=False"):
        solver.step().twists(x)
    # by reference: new values, rows and counts in the same arrays; another write scale; all columns by default
    J.assign(rng.standard_normal((B, R, n)).astype(np.float32))
    rows_np, active_np = random_dof_rows(B, K, R, rng)
    rows.assign(rows_np)
    active.assign(active_np)
    Y.fill_(float("nan"))
    solver.factor()
    solver.solve(rhs=rhs, on=u, dofs=br.DofRows(Y, rows, scale=0.5), active_columns=active)
    check_dof_rows_solve(solver, u, J.numpy(), rows_np, active_np, Y, y_scale=0.5)
    full = np.stack([rng.permutation(R)[:K] for _ in range(B)]).astype(np.int32)
    Y.fill_(float("nan"))
    solver.solve(rhs=br.DofRows(J, wp.array(full, device=DEVICE), scale=-1.0), on=u, dofs=br.DofRows(Y, wp.array(full, device=DEVICE)))
    check_dof_rows_solve(solver, u, J.numpy(), full, np.full(B, K), Y)


@pytest.mark.parametrize("order", ["dense", "cyclic", "chrono"])
def test_dofs_only_solves_over_frames(order, rng):
    """Frame-major dof rows (``n = frames x dofs``) on the dense and frames plans of a trajectory
    problem with a temporal residual: the rows hold ``-H^-1 (g - J^T)`` (``g`` of the residual)."""
    robot = br.Articulation(parent=(-1, 0, 1), dof_width=(1, 2, 1))
    B, K, R, T = 3, 3, 5, 3
    prob, u, _ = inertia_problem(robot, B, T, rng, smoothing=True)
    sel = br.order.dense(u) if order == "dense" else br.order.frames(u, time=order)
    plan = br.plan(prob, sel)
    n = T * robot.n_dofs
    for kind, specialize in (("serial", False), ("levels", False), ("fused", True)):
        solver = compile_variant(plan, kind, specialize, columns=K, resolve=False)
        solver.linearize()
        solver.factor()
        J_np = rng.standard_normal((B, R, n)).astype(np.float32)
        rows_np, active_np = random_dof_rows(B, K, R, rng)
        Y = wp.full((B, R, n), float("nan"), dtype=wp.float32, device=DEVICE)
        rows = wp.array(rows_np, device=DEVICE)
        solver.solve(rhs=br.DofRows(wp.array(J_np, device=DEVICE), rows, scale=-1.0), on=u, dofs=br.DofRows(Y, rows),
                     active_columns=wp.array(active_np, device=DEVICE))
        check_dof_rows_solve(solver, u, J_np, rows_np, active_np, Y)


@pytest.mark.parametrize("kind,specialize", [("serial", False), ("serial", True), ("levels", False), ("fused", False)])
def test_dof_rows_on_free_blocks(kind, specialize, rng):
    """``DofRows`` on a free block set (a contact solver's joint-space ``H`` as one dense block): ``Y = H^-1 J^T``
    into the caller's rows of the active columns, coordinates frames x blocks x width, against the oracle."""
    B, K, R, w = 5, 3, 4, 7
    o = br.blocks(w, instances=B, count=2, name="q")
    A = rng.standard_normal((B, 2, w, w)).astype(np.float32)
    prob = br.Problem()
    prob.add(br.quadratic(o, A @ np.swapaxes(A, -1, -2) + 3.0 * np.eye(w, dtype=np.float32)), name="mass")
    prob.add(br.coupling(o[1:], o[:1], 0.1 * rng.standard_normal((B, 1, w, w)).astype(np.float32)), name="cross")
    plan = br.plan(prob, br.order.eliminate(o, together=True))
    solver = compile_variant(plan, kind, specialize, columns=K, resolve=False)
    J = rng.standard_normal((B, R, 2 * w)).astype(np.float32)
    rows_np, active_np = random_dof_rows(B, K, R, rng)
    Y = wp.full((B, R, 2 * w), float("nan"), dtype=wp.float32, device=DEVICE)
    solver.factor()
    solver.solve(rhs=br.DofRows(wp.array(J, device=DEVICE), wp.array(rows_np, device=DEVICE), scale=-1.0), on=o,
                 dofs=br.DofRows(Y, wp.array(rows_np, device=DEVICE)), active_columns=wp.array(active_np, device=DEVICE))
    got, sym = Y.numpy(), plan.symbolic
    for i in range(B):
        d = oracle.of_solver(solver, i)
        at = np.concatenate([d.offset[sym.block_id(o, e, 0)] + np.arange(w) for e in range(2)])
        for c in range(active_np[i]):
            v = np.zeros(len(d.g))
            v[at] = J[i, rows_np[i, c]]
            assert_normwise(got[i, rows_np[i, c]], np.linalg.solve(d.H, v)[at], f"instance {i} column {c}", d.H)
        untouched = [r for r in range(R) if r not in set(rows_np[i, :active_np[i]].tolist())]
        assert np.isnan(got[i, untouched]).all(), f"instance {i}: rows {untouched} of inactive columns were written"


@pytest.mark.parametrize("kind,specialize", [("serial", False), ("serial", True), ("levels", False), ("fused", False)])
def test_dof_rows_solve_skips_inactive_columns(kind, specialize, rng):
    """``active_columns`` reaches the sweeps: an instance's inactive columns are not swept (their slabs keep a
    planted sentinel) while its active ones match the oracle; the kept solutions of inactive columns read 0."""
    robot = br.Articulation(parent=(-1, 0, 1, 0), dof_width=(6, 1, 3, 1))
    B, K, R, n = 4, 4, 6, robot.n_dofs
    prob, u, x = inertia_problem(robot, B, None, rng)
    plan = br.plan(prob, br.order.dense(u))
    solver = compile_variant(plan, kind, specialize, columns=K, resolve=False, rhs_tile=K)
    solver.factor()
    rows_np = np.tile(np.arange(K, dtype=np.int32), (B, 1))
    active_np = np.array([0, 1, 3, K], np.int32)
    J = rng.standard_normal((B, R, n)).astype(np.float32)
    Y = wp.full((B, R, n), float("nan"), dtype=wp.float32, device=DEVICE)
    ws, slab = solver.workspace, solver.rows.column_slab
    work = solver.work.numpy()
    work[:, ws.words:] = 7.0  # the slabs of columns 1 .. K - 1
    solver.work.assign(work)
    step = solver.solve(rhs=br.DofRows(wp.array(J, device=DEVICE), wp.array(rows_np, device=DEVICE), scale=-1.0), on=u,
                        dofs=br.DofRows(Y, wp.array(rows_np, device=DEVICE)), active_columns=wp.array(active_np, device=DEVICE))
    check_dof_rows_solve(solver, u, J, rows_np, active_np, Y)
    after = solver.work.numpy()
    for i in range(B):
        for c in range(1, K):
            words = after[i, ws.words + (c - 1) * slab : ws.words + c * slab]
            swept = not np.all(words == 7.0)
            assert swept == (c < active_np[i]), f"instance {i} column {c}: swept={swept} with {active_np[i]} active columns"
    z = step.dofs(u).numpy()
    for i in range(B):
        np.testing.assert_array_equal(z[i, active_np[i]:], 0.0)


def test_dof_rows_solve_is_capturable_and_one_column(rng):
    """After one eager call the DofRows solve records into a graph (no allocation, no host read);
    replaying it reads the caller's new values and counts. K = 1 writes from the workspace itself; the
    specialised serial solver sweeps its columns one per sweep and in tiles of 3, the specialised
    cooperative one in tiles of 2 + 1."""
    robot = br.Articulation(parent=(-1, 0, 1, 0), dof_width=(6, 1, 3, 1))
    B, R, n = 3, 4, robot.n_dofs
    prob, u, _ = inertia_problem(robot, B, None, rng)
    plan = br.plan(prob, br.order.dense(u))
    for K, kind, specialize, rhs_tile in ((1, "serial", True, 1), (3, "serial", True, 1), (3, "serial", True, 3),
                                          (3, "cooperative", True, 2)):
        solver = compile_variant(plan, kind, specialize, columns=3, resolve=False, rhs_tile=rhs_tile)
        J = wp.array(rng.standard_normal((B, R, n)).astype(np.float32), device=DEVICE)
        rows_np, active_np = random_dof_rows(B, K, R, rng)
        rows, active = wp.array(rows_np, device=DEVICE), wp.array(active_np, device=DEVICE)
        Y = wp.full((B, R, n), float("nan"), dtype=wp.float32, device=DEVICE)
        args = {"rhs": br.DofRows(J, rows, scale=-1.0), "on": u, "dofs": br.DofRows(Y, rows), "active_columns": active}
        solver.factor()
        solver.solve(**args)
        with wp.ScopedCapture(device=DEVICE) as capture:
            solver.factor()
            solver.solve(**args)
        J.assign(rng.standard_normal((B, R, n)).astype(np.float32))
        rows_np, active_np = random_dof_rows(B, K, R, rng)
        rows.assign(rows_np)
        active.assign(active_np)
        Y.fill_(float("nan"))
        wp.capture_launch(capture.graph)
        check_dof_rows_solve(solver, u, J.numpy(), rows_np, active_np, Y)


def test_dof_rows_and_resolve_refuse_bad_input():
    rng = np.random.default_rng(6)
    robot = br.Articulation(parent=(-1, 0, 1, 0), dof_width=(6, 1, 3, 1))
    B, K, R, n = 2, 2, 3, robot.n_dofs
    prob, u, x = inertia_problem(robot, B, None, rng)
    J = wp.zeros((B, R, n), dtype=wp.float32, device=DEVICE)
    rows = wp.zeros((B, K), dtype=wp.int32, device=DEVICE)
    with pytest.raises(ValueError, match=r"br.DofRows: array must be a float32 wp.array of shape \(B, R, n\).*got ndarray"):
        br.DofRows(np.zeros((B, R, n), np.float32), rows)
    with pytest.raises(ValueError, match=r"array must be a float32 wp.array .* got a float64 wp.array of shape \(2, 3, 11\)"):
        br.DofRows(wp.zeros((B, R, n), dtype=wp.float64, device=DEVICE), rows)
    with pytest.raises(ValueError, match=r"array must be .* got a float32 wp.array of shape \(2, 33\)"):
        br.DofRows(J.reshape((B, R * n)), rows)
    with pytest.raises(ValueError, match=r"br.DofRows: rows must be an int32 wp.array of shape \(B, K\)"):
        br.DofRows(J, wp.zeros((B, K), dtype=wp.float32, device=DEVICE))
    with pytest.raises(ValueError, match=r"rows has shape \(3, 2\) but array has 2 instances"):
        br.DofRows(J, wp.zeros((3, K), dtype=wp.int32, device=DEVICE))
    with pytest.raises(ValueError, match="scale must be a real number"):
        br.DofRows(J, rows, scale="-1")
    tree = br.plan(prob, br.order.tree(u))
    with pytest.raises(ValueError, match=r"resolve=False builds a dofs-only solver, but front 0 \(V = u\[body2\]\) has in its "
                                         r"separator the twist x\[body1\]; use resolve=True, or the dense or frames order"):
        br.compile(tree, br.Schedule.serial(tree), device=DEVICE, resolve=False)
    with pytest.raises(ValueError, match="resolve must be a bool"):
        br.compile(tree, br.Schedule.serial(tree), device=DEVICE, resolve="no")
    dense = br.plan(prob, br.order.dense(u))
    solver = br.compile(dense, br.Schedule.serial(dense), device=DEVICE, columns=K, resolve=False)
    solver.factor()
    with pytest.raises(ValueError, match="lives on the tangents; pass on= the tangent set u"):
        solver.solve(rhs=br.DofRows(J, rows), on=x)
    with pytest.raises(ValueError, match=r"columns=3; this solver was compiled for 1..2 columns"):
        solver.solve(rhs=br.DofRows(J, wp.zeros((B, 3), dtype=wp.int32, device=DEVICE)), on=u)
    with pytest.raises(ValueError, match=r"columns=1 but rhs.rows selects 2 columns"):
        solver.solve(rhs=br.DofRows(J, rows), on=u, columns=1)
    with pytest.raises(ValueError, match=r"rhs.array must have shape \(2, R, 11\) .* got \(2, 3, 10\)"):
        solver.solve(rhs=br.DofRows(wp.zeros((B, R, n - 1), dtype=wp.float32, device=DEVICE), rows), on=u)
    with pytest.raises(ValueError, match=r"dofs.array must have shape \(2, R, 11\)"):
        solver.solve(rhs=br.DofRows(J, rows), on=u, dofs=br.DofRows(wp.zeros((B, R, 2 * n), dtype=wp.float32, device=DEVICE), rows))
    with pytest.raises(ValueError, match="dofs.rows selects 1 columns per instance but rhs.rows 2"):
        solver.solve(rhs=br.DofRows(J, rows), on=u, dofs=br.DofRows(J, rows[:, :1]))
    with pytest.raises(ValueError, match=r"active_columns must be an int32 wp.array of shape \(2,\) .* got float32 of shape \(2,\)"):
        solver.solve(rhs=br.DofRows(J, rows), on=u, active_columns=wp.zeros(B, dtype=wp.float32, device=DEVICE))
    with pytest.raises(ValueError, match=r"active_columns must be .* got ndarray"):
        solver.solve(rhs=br.DofRows(J, rows), on=u, active_columns=np.zeros(B, np.int32))
    with pytest.raises(ValueError, match="dofs= and active_columns= go with rhs=br.DofRows"):
        solver.solve(rhs=wp.zeros((B, n), dtype=wp.float32, device=DEVICE), on=u, dofs=br.DofRows(J, rows))
    # the plain response solve still works on a dofs-only solver
    v = rng.standard_normal((B, n)).astype(np.float32)
    got = solver.solve(rhs=wp.array(v, device=DEVICE), on=u).dofs(u).numpy()
    for i in range(B):
        d = oracle.of_solver(solver, i)
        at = dof_coordinates(d, dense.symbolic, u)
        w = np.zeros(len(d.g))
        w[at] = v[i]
        assert_normwise(got[i], -np.linalg.solve(d.H, d.g + w)[at], f"instance {i}", d.H)
