"""IKOptimizerBranch and IKSolverBranch (newton_branch.adapters.ik) against Newton's own IKOptimizerLM and IKSolver.

Targets are forward kinematics of fresh random poses within the joint limits, so they are reachable;
both solvers start from the same 17-start protocol (nominal pose + uniform within the limits) unless
a test says otherwise, and must pass the matched-accuracy gate of docs/design.md against each other.
"""

from __future__ import annotations

import newton.ik
import numpy as np
import pytest
import warp as wp
from conftest import assert_gate_against_native, loaded

import newton_branch as br
from newton_branch.adapters import ik

UR10_LINKS = ["wrist_3_link", "forearm_link"]
G1_LINKS = ["left_wrist_yaw_link", "right_wrist_yaw_link", "left_ankle_roll_link", "right_ankle_roll_link"]


def _robot(name):
    return loaded(name)


def _random_pose(model, rng, n, spread=None):
    """``(n, n_coords)`` joint coordinates: the nominal pose with every limited scalar dof drawn
    uniformly inside its limits (within +-2 rad), or, with ``spread``, perturbed uniformly by up to
    ``spread`` [rad] and clipped to the limits (the paper's perturbed nominal pose)."""
    nominal = model.joint_q.numpy().astype(np.float32)
    q = np.tile(nominal, (n, 1))
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    coord = ik.dof_coordinates(model)
    for d in range(model.joint_dof_count):
        if hi[d] - lo[d] < 1e5:
            c = coord[d]
            if spread is None:
                q[:, c] = rng.uniform(max(lo[d], -2.0), min(hi[d], 2.0), n)
            else:
                q[:, c] = np.clip(nominal[c] + rng.uniform(-spread, spread, n), lo[d], hi[d])
    return q


def _targets(model, links, q):
    robot = br.Articulation.from_newton(model)
    pose = ik.forward_kinematics(model, q)[:, [robot.body_index(link) for link in links]]
    return pose[..., :3].copy(), pose[..., 3:].copy()


def test_new_trap_overrides_run(monkeypatch, rng):
    """IKOptimizerLM.__new__ would return Newton's specialised class; ours must be in the MRO, our
    methods must run and native's tiled solve must not."""
    loaded = _robot("ur10")
    model = loaded.model
    q = _random_pose(model, rng, 2)
    objectives = ik.make_objectives(model, UR10_LINKS, *_targets(model, UR10_LINKS, q))
    opt = ik.IKOptimizerBranch(model, 2, objectives, schedule="serial")
    mro = type(opt).__mro__
    assert isinstance(opt, ik.IKOptimizerBranch) and mro[1] is ik.IKOptimizerBranch and newton.ik.IKOptimizerLM in mro
    owner = next(c for c in mro if "_solve_tiled" in c.__dict__)
    assert owner is ik.IKOptimizerBranch
    assert type(ik.IKOptimizerBranch(model, 2, objectives, schedule="serial")) is type(opt)  # own cache
    native_type = type(newton.ik.IKOptimizerLM(model, 2, objectives))
    assert native_type not in mro

    calls = {"_solve_and_integrate": 0, "_jacobian_at": 0, "_residuals_analytic": 0}  # the step's solve runs in _solve_and_integrate
    for name in calls:
        original = getattr(ik.IKOptimizerBranch, name)

        def counted(self, *a, _name=name, _f=original, **k):
            calls[_name] += 1
            return _f(self, *a, **k)

        monkeypatch.setattr(ik.IKOptimizerBranch, name, counted)

    def refuse(*a, **k):
        raise AssertionError("native _solve_tiled ran")

    monkeypatch.setattr(native_type, "_solve_tiled", refuse)
    q0 = wp.array(np.tile(model.joint_q.numpy(), (2, 1)), dtype=wp.float32, device=model.device)
    out = wp.zeros_like(q0)
    opt.step(q0, out, iterations=3)
    assert calls == {"_solve_and_integrate": 3, "_jacobian_at": 3, "_residuals_analytic": 4}
    assert np.all(np.isfinite(out.numpy())) and not np.array_equal(out.numpy(), q0.numpy())


def test_default_configuration_by_robot_size(rng):
    """Plan-specialised serial on CUDA, and on the CPU up to SPECIALIZE_MAX_DOFS solved dofs (its
    compile time grows with the plan), plan-specialised instance blocks above; specialize=True alone picks
    the serial schedule."""
    assert ik.default_configuration(6, 1, "cpu") == ("tree", "serial", True)
    assert ik.default_configuration(ik.SPECIALIZE_MAX_DOFS, 16384, "cpu") == ("tree", "serial", True)
    assert ik.default_configuration(ik.SPECIALIZE_MAX_DOFS + 1, 1, "cpu") == ("tree", "instance_blocks", True)
    loaded = _robot("ur10")
    model = loaded.model
    q = _random_pose(model, rng, 1)
    objectives = ik.make_objectives(model, UR10_LINKS, *_targets(model, UR10_LINKS, q))
    opt = ik.IKOptimizerBranch(model, 1, objectives, order="dense", specialize=True)
    assert (opt.order, opt.schedule_kind, opt.specialize) == ("dense", "serial", True)


def test_residuals_and_costs_equal_native(rng):
    """Our one-launch residual evaluation reproduces Newton's objective kernels row for row (offsets,
    weights, joint limits, posture), so costs are the same numbers."""
    loaded = _robot("g1")
    model = loaded.model
    n = 3
    q_t = _random_pose(model, rng, n)
    pos, rot = _targets(model, G1_LINKS, q_t)
    E = len(G1_LINKS)
    offsets = rng.uniform(-0.1, 0.1, (E, 3)).astype(np.float32)
    rot_off = rng.standard_normal((E, 4)).astype(np.float32)
    rot_off /= np.linalg.norm(rot_off, axis=1, keepdims=True)
    objectives = ik.make_objectives(model, G1_LINKS, pos + 0.05 * rng.standard_normal(pos.shape).astype(np.float32), rot,
                                    offsets=offsets, rotation_offsets=rot_off, position_weight=float(rng.uniform(0.5, 2)),
                                    rotation_weight=float(rng.uniform(0.5, 2)), limit_weight=float(rng.uniform(1, 10)))
    weights = np.zeros(model.joint_dof_count, np.float32)
    weights[6:] = rng.uniform(0.0, 0.5, model.joint_dof_count - 6)
    objectives.append(ik.IKObjectivePosture(_random_pose(model, rng, 1)[0], weights))
    q = _random_pose(model, rng, n)
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    coord = ik.dof_coordinates(model)
    q[:, coord[10]] = hi[10] + 0.3  # two limits violated
    q[:, coord[20]] = lo[20] - 0.2
    qa = wp.array(q, dtype=wp.float32, device=model.device)
    ours = ik.IKOptimizerBranch(model, n, objectives, schedule="serial")
    ours_cost = ours.compute_costs(qa).numpy().copy()
    ours_r = ours.residuals.numpy().copy()
    native = newton.ik.IKOptimizerLM(model, n, objectives, jacobian_mode=newton.ik.IKJacobianType.ANALYTIC)
    native_cost = native.compute_costs(qa).numpy()
    native_r = native.residuals.numpy()
    assert np.abs(native_r).max() > 0.1 and ours_r.shape == native_r.shape
    np.testing.assert_allclose(ours_r, native_r, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ours_cost, native_cost, rtol=1e-5)


@pytest.mark.parametrize("finish", ["tiled", "thread per row"])
def test_lm_iterations_equal_native(finish, monkeypatch, rng):
    """The same LM iteration as native: step, predicted reduction, proposed cost and damping agree with
    IKOptimizerLM (analytic rows) at every iteration up to the first rejected step, after which native
    linearizes at the rejected proposal's poses and we at the current ones (the paper's divergence).
    Both predicted-reduction kernels (few rows: one block per row; many: one thread per row)."""
    if finish != "tiled":
        monkeypatch.setattr(ik.optimizer, "FINISH_TILED_MAX_ROWS", 0)
    loaded = _robot("ur10")
    model = loaded.model
    n = 3
    pos, rot = _targets(model, UR10_LINKS, _random_pose(model, rng, n))
    objectives = ik.make_objectives(model, UR10_LINKS, pos, rot)
    q0 = _random_pose(model, rng, n)
    traces = []
    for opt in (ik.IKOptimizerBranch(model, n, objectives, order="dense", schedule="levels"),
                newton.ik.IKOptimizerLM(model, n, objectives, jacobian_mode=newton.ik.IKJacobianType.ANALYTIC)):
        q = wp.array(q0, dtype=wp.float32, device=model.device)
        trace = []
        for it in range(6):
            if it == 0:
                opt.step(q, q, iterations=1)
            else:
                opt._step(q, iteration=it)
            trace.append([opt.dq_dof.numpy().copy(), opt.pred_reduction.numpy().copy(), opt.costs_proposed.numpy().copy(),
                          opt.lambda_values.numpy().copy(), opt.accept_flags.numpy().copy()])
        traces.append(trace)
    compared = 0
    for ours, native in zip(*traces):
        for a, b in zip(ours[:3], native[:3]):  # step, predicted reduction, proposed cost: before the decision
            np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-5)
        compared += 1
        if not (ours[4].all() and native[4].all()):
            # a step whose gain ratio sits at rho_min may go either way in float32: compare no further
            break
        np.testing.assert_allclose(ours[3], native[3], rtol=2e-3, atol=2e-5)  # damping after an accepted step
    assert compared >= 1


@pytest.mark.parametrize("name,links", [("ur10", UR10_LINKS), ("g1", G1_LINKS)])
def test_fewer_launch_iteration_equals_newtons_sequence_bitwise(name, links, monkeypatch, rng):
    """``IKOptimizerBranch._step`` (the current cost only at iteration 0, no residual copy or step zeroing,
    cost + ratio test + update in one launch) gives the same coordinates, costs, residuals, damping and
    decisions, bit for bit, as Newton's own ``IKOptimizerLM._step`` sequence run on the same optimizer
    (its overridden residuals, Jacobian step and solve), over 12 iterations, in fewer launches; costs,
    steps and proposals poisoned with NaN first. Two ratio thresholds (0.8, and 3.0, which rejects most
    steps: Newton's ratio is about 2 for an exact quadratic model, its cost being |r|^2) so that accepted
    and rejected steps both occur."""
    model = _robot(name).model
    n = 6
    pos, rot = _targets(model, links, _random_pose(model, rng, n))
    q0 = _random_pose(model, rng, n)
    decisions = []
    for rho_min in (0.8, 3.0):
        runs, launches = [], []
        for step in ("ours", "newton"):
            opt = ik.IKOptimizerBranch(model, n, ik.make_objectives(model, links, pos, rot), rho_min=rho_min, order="tree", schedule="serial")
            # (not the residual buffers: rows of unlimited, unweighted dofs are never written, by design zero)
            for a in (opt.costs, opt.costs_proposed, opt.dq_dof, opt.pred_reduction, opt.joint_q_proposed):
                a.fill_(float("nan"))
            q = wp.array(q0, dtype=wp.float32, device=model.device)
            opt.lambda_values.fill_(opt.lambda_initial)
            run = newton.ik.IKOptimizerLM._step if step == "newton" else ik.IKOptimizerBranch._step
            count = [0]
            real = wp.launch

            def counting(*args, real=real, count=count, **kwargs):
                count[0] += 1
                return real(*args, **kwargs)

            trace = []
            for it in range(12):
                opt._iteration = it  # what our _step records for the kinematics refresh; Newton's does not
                monkeypatch.setattr(wp, "launch", counting)
                run(opt, q, iteration=it)
                monkeypatch.setattr(wp, "launch", real)
                trace.append([a.numpy().copy() for a in (q, opt.costs, opt.residuals, opt.lambda_values, opt.accept_flags, opt.dq_dof,
                                                         opt.pred_reduction)])
            runs.append(trace)
            launches.append(count[0])
        for it, (ours, native) in enumerate(zip(*runs)):
            for a, b, what in zip(ours, native, ("joint_q", "costs", "residuals", "lambda", "accept", "dq_dof", "pred_reduction")):
                np.testing.assert_array_equal(a, b, err_msg=f"{what} after iteration {it} (rho_min {rho_min})")
        assert launches[0] < launches[1], launches
        decisions += [t[4] for t in runs[0]]
    decisions = np.concatenate(decisions)
    assert decisions.any() and not decisions.all(), "no accepted and rejected steps"


MAX_REFRESH_ITERATIONS = 32


def test_refreshed_kinematics_are_fk_at_the_current_coordinates(rng):
    """At every linearization the poses, motion subspaces and solved-dof coordinates the solver reads
    equal Newton's FK and motion subspaces at the current coordinates, bit for bit, on rows that
    accepted and rows that rejected their last step (one refresh launch selects the proposed poses)."""
    loaded = _robot("g1")
    model = loaded.model
    n = 8
    pos, rot = _targets(model, G1_LINKS, _random_pose(model, rng, n))
    objectives = ik.make_objectives(model, G1_LINKS, pos, rot)
    opt = ik.IKOptimizerBranch(model, n, objectives, rho_min=0.6, locked_joints=["left_knee_joint"])
    native = newton.ik.IKOptimizerLM(model, n, objectives, jacobian_mode=newton.ik.IKJacobianType.ANALYTIC)
    seen, decisions = [], []
    linearize = opt.solver.linearize

    _, red = ik.reduced_articulation(br.Articulation.from_newton(model), opt.locked_bodies)

    def check():  # at every linearization; q (below) is the optimizer's coordinates, updated in place
        native._fk_two_pass(model, q, native.body_q, native.X_local, n)
        native._compute_motion_subspace(joint_q_in=q, body_q=native.body_q, joint_S_s_out=native.joint_S_s)
        np.testing.assert_array_equal(opt.body_q.numpy(), native.body_q.numpy())
        np.testing.assert_array_equal(opt.joint_S_s.numpy(), native.joint_S_s.numpy())
        np.testing.assert_array_equal(opt._S_red.numpy(), native.joint_S_s.numpy()[:, red])
        np.testing.assert_array_equal(opt._q_red.numpy(), q.numpy()[:, ik.dof_coordinates(model)[red]])
        seen.append(opt.accept_flags.numpy().copy())
        linearize()

    opt.solver.linearize = check
    q = wp.array(_random_pose(model, rng, n), dtype=wp.float32, device=model.device)
    opt.step(q, q, iterations=1)
    # at least 7 more iterations, and on until rows have both accepted and rejected a step and been
    # linearized after it (a draw far from its targets can reject for many iterations as lambda grows)
    for it in range(1, MAX_REFRESH_ITERATIONS):
        opt._step(q, iteration=it)
        decisions.append(opt.accept_flags.numpy().copy())
        decided = np.concatenate(decisions[:-1]) if len(decisions) > 1 else np.zeros(0)
        if it >= 7 and decided.any() and not decided.all():
            break
    assert len(seen) == it + 1
    assert decided.any() and not decided.all(), f"no accepted and rejected steps in {it + 1} iterations"


CASES = [
    ("ur10", UR10_LINKS, "tree", "serial"),
    ("ur10", UR10_LINKS, "dense", "paths"),
    ("g1", G1_LINKS, "tree", "levels"),
    ("g1", G1_LINKS, "tree", "instance_blocks"),  # 34 instances: two blocks of 32, the second partial
    ("ur10", UR10_LINKS, "dense", "cooperative"),  # the whole arm on one tile per instance
    ("g1", G1_LINKS, "tree", "fused"),  # the limbs' chains, one block each
]


@pytest.mark.slow
@pytest.mark.parametrize("name,links,order,schedule", CASES, ids=[f"{c[0]}-{c[2]}-{c[3]}" for c in CASES])
def test_matched_accuracy_against_native(name, links, order, schedule, rng):
    """The paper's multi-start protocol (17 starts, 24 iterations, best by cost) with both solvers on
    fixed- and free-root robots, several end-effectors, joint limits active, targets from a perturbed
    nominal pose (paper Sec. V-A), from the same starts.

    24 iterations leave a few problems unsolved, which either solver may then miss (G1, 256 problems on
    the CPU: 99.6% solved by each, branch trailing native beyond the gate's allowances on none and
    leading on one), so the gate allows one chance miss (``conftest.assert_gate_against_native``): a
    chance failure needs two of the ``n`` problems, about ``n^2 p^2 / 2`` with a miss rate ``p`` of a
    few per thousand."""
    loaded = _robot(name)
    model = loaded.model
    n = 8
    pos, rot = _targets(model, links, _random_pose(model, rng, n, spread=0.5))
    seed = int(rng.integers(1 << 30))
    branch = ik.solve(model, links, pos, rot, solver="branch", rng_seed=seed, order=order, schedule=schedule)
    native = ik.solve(model, links, pos, rot, solver="native", rng_seed=seed)
    assert branch.solver._impl.order == order and branch.solver._impl.schedule_kind == schedule
    assert_gate_against_native(model, links, pos, rot, branch.joint_q, branch.costs, native.joint_q, native.costs)


def test_posture_pulls_redundant_joints_to_rest(rng):
    """Position-only targets leave the UR10's wrist redundant; a posture objective on the wrist joints
    brings them to the rest pose while the end-effector still reaches within 1 mm (both solvers)."""
    loaded = _robot("ur10")
    model = loaded.model
    n = 2
    rest = _random_pose(model, rng, 1)[0]
    wrist = [3, 4, 5]
    q_t = _random_pose(model, rng, n)
    q_t[:, wrist] = rest[wrist]  # a reachable pose with the wrist at rest
    links = ["wrist_3_link"]
    pos, _ = _targets(model, links, q_t)
    weights = np.zeros(model.joint_dof_count, np.float32)
    weights[wrist] = 0.05
    common = {"sampler": "uniform", "rng_seed": int(rng.integers(1 << 30))}
    free = ik.solve(model, links, pos, solver="branch", **common)
    pulled = ik.solve(model, links, pos, solver="branch", posture_weights=weights, rest_pose=rest, **common)
    native = ik.solve(model, links, pos, solver="native", posture_weights=weights, rest_pose=rest, **common)
    for res in (free, pulled, native):
        assert ik.ik_metrics(model, res.joint_q, links, pos)["position_max"] < 1e-3
    dist_free = np.abs(free.joint_q[:, wrist] - rest[wrist]).max()
    dist_pulled = np.abs(pulled.joint_q[:, wrist] - rest[wrist]).max()
    assert dist_pulled < 2e-2 < dist_free
    assert_gate_against_native(model, links, pos, None, pulled.joint_q, pulled.costs, native.joint_q, native.costs, chance_misses=None)


def test_posture_rest_pose_is_read_at_every_solve(rng):
    """set_rest_pose between solves: both solvers then give what a solver built with the new rest pose
    gives (same starts), which is not what the old rest pose gave. (Whether the wrist then lies nearer
    the new rest pose depends on the draw: with a weight of 0.05 against the targets, seed 3's problems
    settle on another IK branch farther from it, so the test asks for the change, not its direction.)"""
    loaded = _robot("ur10")
    model = loaded.model
    n = 2
    wrist = [3, 4, 5]
    rest_a, rest_b = _random_pose(model, rng, 2)
    q_t = _random_pose(model, rng, n)
    links = ["wrist_3_link"]
    pos, _ = _targets(model, links, q_t)
    weights = np.zeros(model.joint_dof_count, np.float32)
    weights[wrist] = 0.05
    common = {"sampler": "uniform", "rng_seed": int(rng.integers(1 << 30)), "posture_weights": weights}
    q0 = wp.array(np.tile(model.joint_q.numpy(), (n, 1)), dtype=wp.float32, device=model.device)
    for solver in ("branch", "native"):
        first = ik.solve(model, links, pos, solver=solver, rest_pose=rest_a, **common)
        ms = first.solver
        posture = next(o for o in ms.objectives if isinstance(o, ik.IKObjectivePosture))
        posture.set_rest_pose(rest_b)
        ms.reset()  # the sampler back to rng_seed: the fresh solver's starts
        out = wp.zeros_like(q0)
        ms.step(q0, out, iterations=24)  # ik.solve's iterations
        again = out.numpy().copy()
        fresh = ik.solve(model, links, pos, solver=solver, rest_pose=rest_b, **common).joint_q
        np.testing.assert_allclose(again, fresh, rtol=1e-5, atol=1e-6, err_msg=solver)
        assert np.abs(again[:, wrist] - first.joint_q[:, wrist]).max() > 1e-3, f"{solver}: the new rest pose changed nothing"
    with pytest.raises(ValueError, match="non-finite"):
        posture.set_rest_pose(np.full_like(rest_b, np.nan))


def test_locked_joints_never_move_with_17_starts(rng):
    """Locked joints (by name and by Newton joint index) are held exactly through 17-seed sampling, for both
    solvers; the other joints still reach the targets. Branch: ``locked_joints`` under Newton's uniform
    sampler, and the same joints as Newton's ``joint_dof_mask`` under the protocol sampler; native: the
    mask under the protocol sampler (Newton's ``IKSolver`` allows a mask only without sampling)."""
    loaded = _robot("ur10")
    model = loaded.model
    robot = loaded.articulation
    n = 2
    q_in = _random_pose(model, rng, n)
    locked_coords = [2, 4]  # elbow_joint, wrist_2_joint
    q_t = _random_pose(model, rng, n)
    q_t[:, locked_coords] = q_in[:, locked_coords]
    links = ["wrist_3_link"]
    pos, _ = _targets(model, links, q_t)
    wrist_2_joint = int(np.flatnonzero(model.joint_child.numpy() == robot.body_index("wrist_2_link"))[0])
    locked = ["elbow_joint", wrist_2_joint]  # by name and by Newton joint index
    mask = wp.array(ik.locked_dof_mask(model, locked), dtype=wp.bool, device=model.device)
    for solver, held in (("branch", {"sampler": "uniform", "locked_joints": locked}),
                         ("branch", {"sampler": "protocol", "joint_dof_mask": mask}),
                         ("native", {"sampler": "protocol", "joint_dof_mask": mask})):
        res = ik.solve(model, links, pos, solver=solver, joint_q=q_in, rng_seed=int(rng.integers(1 << 30)), **held)
        ms = res.solver
        assert ms.n_seeds == 17
        expanded = ms.joint_q_expanded.numpy()
        assert np.array_equal(expanded[:, locked_coords], np.repeat(q_in[:, locked_coords], 17, axis=0)), (solver, held["sampler"])
        assert np.array_equal(res.joint_q[:, locked_coords], q_in[:, locked_coords])
        free = [c for c in range(6) if c not in locked_coords]
        assert np.unique(expanded[:, free[0]]).size > 17  # the others were sampled
        assert ik.ik_metrics(model, res.joint_q, links, pos)["position_max"] < 1e-3
    opt = ik.IKOptimizerBranch(model, 2, ik.make_objectives(model, links, pos), locked_joints=locked)
    assert opt.u.robot.n_dofs == 4 and opt.locked_bodies == tuple(sorted(robot.body_index(b) for b in ("forearm_link", "wrist_2_link")))


def test_bad_inputs_fail_before_any_launch(monkeypatch, rng):
    loaded = _robot("ur10")
    model = loaded.model
    pos, rot = _targets(model, UR10_LINKS, _random_pose(model, rng, 2))
    good = ik.make_objectives(model, UR10_LINKS, pos, rot)
    nan_pos = pos.copy()
    nan_pos[1, 0, 2] = np.nan
    nan_objectives = ik.make_objectives(model, UR10_LINKS, pos, rot)
    nan_objectives[0].target_positions = wp.array(nan_pos[:, 0], dtype=wp.vec3, device=model.device)
    bad_link = ik.make_objectives(model, UR10_LINKS, pos, rot)
    bad_link[2].link_index = 99

    launched = []
    monkeypatch.setattr(wp, "launch", lambda *a, **k: launched.append(a))
    monkeypatch.setattr(wp, "launch_tiled", lambda *a, **k: launched.append(a))
    with pytest.raises(ValueError, match="locked joint 'no_such_joint' does not exist"):
        ik.IKSolverBranch(model, 2, good, sampler="protocol", n_seeds=17, locked_joints=["no_such_joint"])
    with pytest.raises(ValueError, match="locked joint 17 does not exist"):
        ik.IKOptimizerBranch(model, 2, good, locked_joints=[17])
    with pytest.raises(ValueError, match=r"link 99 is not a body"):
        ik.IKOptimizerBranch(model, 2, bad_link)
    with pytest.raises(ValueError, match=r"objective 0 .*'ur10/wrist_3_link'.*problems \[1\] are not finite"):
        ik.IKSolverBranch(model, 2, nan_objectives, sampler="protocol", n_seeds=17)  # native is Newton's IKSolver: no check
    with pytest.raises(ValueError, match="link 'no_such_link'"):
        ik.solve(model, ["no_such_link"], pos[:, :1], rot[:, :1])
    with pytest.raises(ValueError, match="position targets of link 'wrist_3_link' are not finite"):
        ik.solve(model, UR10_LINKS, nan_pos, rot)
    with pytest.raises(ValueError, match="IKObjectivePosture: posture_weights has 3 entries"):
        ik.make_objectives(model, UR10_LINKS, pos, rot, posture_weights=np.ones(3))
    with pytest.raises(ValueError, match="IKObjectivePosture: posture_weights has 3 entries"):
        ik.IKSolverBranch(model, 2, [*good, ik.IKObjectivePosture(model.joint_q, np.ones(3))])
    with pytest.raises(ValueError, match="schedule 'tiled'"):
        ik.IKOptimizerBranch(model, 2, good, schedule="tiled")
    assert launched == []


def test_multistart_solve_captures_and_replays(rng):
    """A whole multi-start solve (seed, sample, 24 LM iterations, costs, selection) recorded with
    wp.ScopedCapture replays to the eager result, and re-reads targets changed in place."""
    loaded = _robot("ur10")
    model = loaded.model
    n = 2
    pos, rot = _targets(model, UR10_LINKS, _random_pose(model, rng, n))
    objectives = ik.make_objectives(model, UR10_LINKS, pos, rot)
    ms = ik.IKSolverBranch(model, n, objectives, sampler="protocol", n_seeds=4, schedule="levels")
    q_in = wp.array(_random_pose(model, rng, n), dtype=wp.float32, device=model.device)
    eager = wp.zeros_like(q_in)
    ms.reset()
    ms.step(q_in, eager, iterations=24)
    eager_q, eager_cost = eager.numpy().copy(), ik.best_costs(ms)
    replayed = wp.zeros_like(q_in)
    with wp.ScopedCapture(device=model.device) as capture:
        ms.reset()
        ms.step(q_in, replayed, iterations=24)
    replayed.zero_()
    wp.capture_launch(capture.graph)
    np.testing.assert_array_equal(replayed.numpy(), eager_q)
    np.testing.assert_array_equal(ik.best_costs(ms), eager_cost)
    pos2, rot2 = _targets(model, UR10_LINKS, _random_pose(model, rng, n))
    for e in range(len(UR10_LINKS)):  # objectives: position, rotation per link, then the limits
        objectives[2 * e].set_target_positions(wp.array(pos2[:, e], dtype=wp.vec3, device=model.device))
        objectives[2 * e + 1].set_target_rotations(wp.array(rot2[:, e], dtype=wp.vec4, device=model.device))
    wp.capture_launch(capture.graph)
    assert not np.array_equal(replayed.numpy(), eager_q)
    ms.reset()
    ms.step(q_in, eager, iterations=24)
    np.testing.assert_array_equal(replayed.numpy(), eager.numpy())


@pytest.mark.parametrize("name,links", [("ur10", UR10_LINKS), ("g1", G1_LINKS), ("allegro", None)])
def test_one_pass_forward_kinematics_is_newtons_two_pass_bitwise(name, links, rng):
    """``kernels.fk_one_pass`` (each thread forms its ancestors' local transforms itself) gives Newton's
    ``_fk_two_pass`` poses and local transforms bit for bit; outputs poisoned with NaN first."""
    from newton_branch.adapters.ik import kernels

    model = _robot(name).model
    n = 5
    q = wp.array(_random_pose(model, rng, n), dtype=wp.float32, device=model.device)
    objectives = ik.make_objectives(model, links, *_targets(model, links, _random_pose(model, rng, n))) if links else \
        [newton.ik.IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper)]
    opt = ik.IKOptimizerBranch(model, n, objectives, order="tree", schedule="levels")
    out = []
    for one_pass in (True, False):
        body_q = wp.empty((n, model.body_count), dtype=wp.transform, device=model.device)
        X_local = wp.empty((n, model.joint_count), dtype=wp.transform, device=model.device)
        for a in (body_q, X_local):
            a.fill_(wp.transform(wp.vec3(float("nan")), wp.quat(float("nan"), 0.0, 0.0, 1.0)))
        if one_pass:
            m = model
            wp.launch(kernels.fk_one_pass, dim=(n, m.joint_count), device=m.device,
                      inputs=[m.joint_type, m.joint_articulation, q, m.joint_q_start, m.joint_qd_start, m.joint_axis, m.joint_dof_dim,
                              m.joint_X_p, m.joint_X_c, m.joint_parent, m.joint_child, m.joint_ancestor], outputs=[X_local, body_q])
        else:
            opt._fk_two_pass(model, q, body_q, X_local, n)
        out.append((body_q.numpy(), X_local.numpy()))
    assert np.isfinite(out[1][0]).all()
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
