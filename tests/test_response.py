"""``Solver.response_blocks(x, bodies=, out=)``: ``(A H^-1 A^T)_bb`` of an inertia problem against the
float64 oracle (dense ``H`` and twist Jacobian ``A`` from the problem's own arrays), under every plan,
schedule and specialised variant and with one, six or eight right-hand sides per sweep; outputs poisoned
first; symmetric; capturable; bad input refused before any launch. The split blocks (``split=``, Steel's
mass splitting) against the oracle's weighted children-first elimination, under every schedule. MuJoCo's ``mj_fullM`` as the external
oracle of ``H``: ``tests/test_mujoco_inertia.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from test_solver import DEVICE, VARIANTS, compile_variant, random_blocks, random_inertias

import newton_branch as br
from newton_branch import oracle
from newton_branch.apps.problems import reach

# a free root, a welded body, ball-like and two-dof joints: every kind of twist a response reads
ROBOT = br.Articulation(parent=(-1, 0, 1, 1, 0, 4), dof_width=(6, 0, 3, 1, 2, 1))


def inertia_problem(rng, robot=ROBOT, B=3):
    u, x, _ = random_blocks(robot, B, None, rng)
    prob = br.Problem()
    prob.add(br.quadratic(x, random_inertias(B, robot.n_bodies, rng)), name="inertia")
    prob.add(br.damping(u, weight=rng.uniform(0.05, 0.2, robot.n_dofs).astype(np.float32)), name="armature")
    return prob, u, x


def expected(solver, x, bodies):
    """``(B, len(bodies), 6, 6)``: ``A_b H^-1 A_b^T`` in float64 from the oracle's dense system."""
    sym = solver.symbolic
    out = np.zeros((solver.B, len(bodies), 6, 6))
    for i in range(solver.B):
        d = oracle.of_solver(solver, i)
        Hinv = np.linalg.inv(d.H)
        for k, b in enumerate(bodies):
            A = d.twist_jacobian[sym.block_id(x, b, 0)]
            out[i, k] = A @ Hinv @ A.T
    return out


def check(solver, x, bodies=None, what=""):
    solver.work.fill_(float("nan"))
    solver.factor()
    names = list(range(x.robot.n_bodies)) if bodies is None else bodies
    out = wp.full((solver.B, len(names), 6, 6), float("nan"), dtype=wp.float32, device=DEVICE)
    got = solver.response_blocks(x, bodies=bodies, out=out).numpy()
    want = expected(solver, x, [x.robot.body_index(b) for b in names])
    err = np.abs(got - want).max() / np.abs(want).max()
    assert err < 1e-4, f"{what}: relative error {err:.3g}"
    np.testing.assert_allclose(got, np.swapaxes(got, -1, -2), atol=1e-5 * np.abs(want).max(), err_msg=f"{what}: not symmetric")
    return got


@pytest.mark.parametrize("order", ["tree", "dense"])
def test_response_blocks_fast_variants(order, rng):
    prob, u, x = inertia_problem(rng)
    plan = br.plan(prob, getattr(br.order, order)(u))
    for kind, specialize, columns in (("serial", True, 1), ("levels", False, 8)):
        check(compile_variant(plan, kind, specialize, columns=columns), x, what=f"{order} {kind} columns={columns}")


@pytest.mark.slow
@pytest.mark.parametrize("order", ["tree", "dense"])
def test_response_blocks_every_schedule(order, rng):
    prob, u, x = inertia_problem(rng)
    plan = br.plan(prob, getattr(br.order, order)(u))
    for kind, specialize in VARIANTS:
        for columns in (1, 6, 8):  # 36 columns: one per sweep, six per body, and chunks that straddle bodies
            check(compile_variant(plan, kind, specialize, columns=columns), x,
                  what=f"{order} plan, {kind} (specialize={specialize}), columns={columns}")


def split_expected(solver, x, u, bodies, weights):
    """``(B, len(bodies), 6, 6)``: the oracle's ``sum_k w_k y_k y_k^T`` with the joints children first."""
    sym, robot = solver.symbolic, x.robot
    joints = [b for b in robot.postorder if robot.dof_width[b] > 0]
    blocks = [sym.block_id(u, b, 0) for b in joints]
    out = np.zeros((solver.B, len(bodies), 6, 6))
    for i in range(solver.B):
        d = oracle.of_solver(solver, i)
        w = np.concatenate([weights[i, robot.dof_start[b]:robot.dof_start[b] + robot.dof_width[b]] for b in joints])
        for k, b in enumerate(bodies):
            out[i, k] = d.split_response(d.twist_jacobian[sym.block_id(x, b, 0)], blocks, w)
    return out


def check_split(solver, x, u, rng, bodies=None, what=""):
    solver.work.fill_(float("nan"))
    solver.factor()
    names = list(range(x.robot.n_bodies)) if bodies is None else bodies
    weights = rng.integers(1, 4, size=(solver.B, x.robot.n_dofs)).astype(np.float32)  # Steel's counts: 1, 2, 3 bodies
    poison = {k: wp.full((solver.B, len(names), 6, 6), float("nan"), dtype=wp.float32, device=DEVICE) for k in ("out", "split")}
    exact, split = solver.response_blocks(x, bodies=bodies, out=poison["out"], split=wp.array(weights, device=DEVICE),
                                          split_out=poison["split"])
    index = [x.robot.body_index(b) for b in names]
    scale = np.abs(expected(solver, x, index)).max()
    np.testing.assert_allclose(exact.numpy(), expected(solver, x, index), atol=1e-4 * scale, err_msg=f"{what}: exact")
    want = split_expected(solver, x, u, index, weights)
    err = np.abs(split.numpy() - want).max() / np.abs(want).max()
    assert err < 1e-4, f"{what}: split blocks, relative error {err:.3g}"
    ones = solver.response_blocks(x, bodies=bodies, split=wp.ones((solver.B, x.robot.n_dofs), dtype=wp.float32, device=DEVICE))[1]
    np.testing.assert_allclose(ones.numpy(), exact.numpy(), atol=1e-4 * scale, err_msg=f"{what}: unit weights are not the exact blocks")
    assert np.all(np.linalg.eigvalsh(split.numpy().astype(np.float64) - exact.numpy()) > -1e-4 * scale), f"{what}: split < exact"


def test_split_blocks_fast_variants(rng):
    prob, u, x = inertia_problem(rng)
    plan = br.plan(prob, br.order.tree(u))
    for kind, specialize, columns in (("serial", True, 1), ("levels", False, 8)):
        check_split(compile_variant(plan, kind, specialize, columns=columns), x, u, rng, what=f"{kind} columns={columns}")


@pytest.mark.slow
def test_split_blocks_every_schedule(rng):
    prob, u, x = inertia_problem(rng)
    plan = br.plan(prob, br.order.tree(u))
    for kind, specialize in VARIANTS:
        for columns in (1, 8):
            check_split(compile_variant(plan, kind, specialize, columns=columns), x, u, rng, bodies=[5, 1, 3],
                        what=f"{kind} (specialize={specialize}), columns={columns}")


def test_split_blocks_refuse_an_order_without_per_joint_terms(rng):
    prob, u, x = inertia_problem(rng)
    solver = compile_variant(br.plan(prob, br.order.dense(u)), "serial", False)
    solver.factor()
    weights = wp.ones((3, ROBOT.n_dofs), dtype=wp.float32, device=DEVICE)
    with pytest.raises(NotImplementedError, match=r"split= needs every joint eliminated after its descendants.*br.order.tree"):
        solver.response_blocks(x, split=weights)
    tree = compile_variant(br.plan(prob, br.order.tree(u)), "serial", False)
    with pytest.raises(ValueError, match=r"split must be a float32 wp.array of shape \(3, 13\)"):
        tree.response_blocks(x, split=wp.ones((3, 12), dtype=wp.float32, device=DEVICE))
    with pytest.raises(ValueError, match="split_out= goes with split="):
        tree.response_blocks(x, split_out=wp.zeros((3, 6, 6, 6), dtype=wp.float32, device=DEVICE))


@pytest.mark.parametrize("kind,specialize", [("serial", True), ("levels", False), ("fused", False)])
def test_response_blocks_of_device_slots(kind, specialize, rng):
    """Bodies as per-instance device slots with a count (a contact solver's active bodies): each instance's first
    ``count[i]`` slots hold its bodies' exact and split blocks (other slots untouched, the sweeps skip their
    columns), against the oracle; a count of 0 and of every slot among them."""
    prob, u, x = inertia_problem(rng)
    solver = compile_variant(br.plan(prob, br.order.tree(u)), kind, specialize, columns=8)
    solver.factor()
    B, P = solver.B, 4
    slots = np.stack([rng.permutation(ROBOT.n_bodies)[:P] for _ in range(B)]).astype(np.int32)
    count = np.array([0, P, 2], np.int32)
    weights = rng.integers(1, 4, size=(B, ROBOT.n_dofs)).astype(np.float32)
    out, split_out = (wp.full((B, P, 6, 6), float("nan"), dtype=wp.float32, device=DEVICE) for _ in range(2))
    solver.response_blocks(x, bodies=wp.array(slots, device=DEVICE), count=wp.array(count, device=DEVICE), out=out,
                           split=wp.array(weights, device=DEVICE), split_out=split_out)
    got, got_split = out.numpy(), split_out.numpy()
    for i in range(B):
        want = expected(solver, x, slots[i, :count[i]].tolist())[i] if count[i] else np.zeros((0, 6, 6))
        want_split = split_expected(solver, x, u, slots[i, :count[i]].tolist(), weights)[i] if count[i] else np.zeros((0, 6, 6))
        scale = max(1.0, np.abs(want).max(initial=0.0))
        np.testing.assert_allclose(got[i, :count[i]], want, atol=1e-4 * scale, err_msg=f"instance {i}: exact")
        np.testing.assert_allclose(got_split[i, :count[i]], want_split, atol=1e-4 * max(scale, np.abs(want_split).max(initial=0.0)),
                                   err_msg=f"instance {i}: split")
        assert np.isnan(got[i, count[i]:]).all() and np.isnan(got_split[i, count[i]:]).all(), f"instance {i}: slots past its count written"
    with pytest.raises(ValueError, match="need count="):
        solver.response_blocks(x, bodies=wp.array(slots, device=DEVICE))
    with pytest.raises(ValueError, match=r"count must be an int32 wp.array of shape \(3,\)"):
        solver.response_blocks(x, bodies=wp.array(slots, device=DEVICE), count=wp.zeros(2, dtype=wp.int32, device=DEVICE))
    with pytest.raises(ValueError, match="count= goes with bodies given as device slots"):
        solver.response_blocks(x, bodies=[1, 2], count=wp.zeros(B, dtype=wp.int32, device=DEVICE))


def test_a_subset_of_bodies_by_name_and_the_welded_body(rng):
    robot = br.Articulation(parent=ROBOT.parent, dof_width=ROBOT.dof_width, body_names=tuple(f"link{b}" for b in range(6)))
    prob, u, x = inertia_problem(rng, robot)
    solver = compile_variant(br.plan(prob, br.order.tree(u)), "serial", False, columns=6)
    got = check(solver, x, bodies=["link5", "link1", 2], what="subset")
    assert got.shape == (3, 3, 6, 6)


def test_response_blocks_replay_from_a_capture(rng):
    prob, u, x = inertia_problem(rng)
    solver = compile_variant(br.plan(prob, br.order.tree(u)), "serial", True, columns=6)
    solver.factor()
    out = wp.zeros((3, ROBOT.n_bodies, 6, 6), dtype=wp.float32, device=DEVICE)
    eager = solver.response_blocks(x, out=out).numpy().copy()
    with wp.ScopedCapture(device=DEVICE) as capture:
        solver.factor()
        solver.response_blocks(x, out=out)
    out.fill_(float("nan"))
    solver.work.fill_(float("nan"))
    wp.capture_launch(capture.graph)
    np.testing.assert_array_equal(out.numpy(), eager)


def test_response_blocks_refuse_bad_input(rng):
    prob, u, x = inertia_problem(rng)
    plan = br.plan(prob, br.order.dense(u))
    solver = compile_variant(plan, "serial", False)
    solver.factor()
    with pytest.raises(ValueError, match="pass the twist set the problem was built on"):
        solver.response_blocks(random_blocks(ROBOT, 3, None, rng)[1])
    with pytest.raises(ValueError, match=r"out must be a float32 wp.array of shape \(3, 6, 6, 6\)"):
        solver.response_blocks(x, out=wp.zeros((3, 6, 36), dtype=wp.float32, device=DEVICE))
    with pytest.raises((ValueError, IndexError), match="no_such_link|out of range|not"):
        solver.response_blocks(x, bodies=["no_such_link"])
    with pytest.raises(NotImplementedError, match="resolve=False"):
        br.compile(plan, br.Schedule.serial(plan), device=DEVICE, resolve=False).response_blocks(x)
    with_residual = br.Problem()
    with_residual.add(br.quadratic(x, random_inertias(3, ROBOT.n_bodies, rng)))
    with_residual.add(br.damping(u, weight=0.1))
    with_residual.add(reach, b=x[5], target=np.zeros(3, np.float32), offset=(0.0, 0.0, 0.0), name="reach")
    rp = br.plan(with_residual, br.order.tree(u))
    with pytest.raises(ValueError, match=r"residual terms \(reach\)"):
        compile_variant(rp, "serial", False).response_blocks(x)
    uT, xT, _ = random_blocks(ROBOT, 2, 3, rng)
    framed = br.Problem()
    framed.add(br.quadratic(xT, random_inertias(2, ROBOT.n_bodies, rng)[:, None].repeat(3, axis=1)))
    framed.add(br.damping(uT, weight=0.1))
    fp = br.plan(framed, br.order.dense(uT))
    with pytest.raises(NotImplementedError, match="single-frame twists only"):
        compile_variant(fp, "serial", False).response_blocks(xT)
