"""Code written for Newton runs on the adapter: ``IKOptimizerBranch`` and ``IKSolverBranch`` built exactly
as Newton's own examples and tests build ``IKOptimizerLM`` and ``IKSolver`` (keyword form of
newton/examples/ik/example_ik_franka.py and example_ik_h1.py, positional forms of newton/tests/test_ik.py
with each ``jacobian_mode``) pass the matched-accuracy gate against native built with the very same
arguments; positional arguments bind to ``IKOptimizerLM``'s parameters; ``joint_dof_mask`` holds dofs
exactly, as ``locked_joints`` does; no dense Jacobian is formed; bad input fails before any launch.

Targets are forward kinematics of random poses within the joint limits. As in Newton's examples,
which track a moving target from the previous solution, each problem starts from a nearby pose (its
target pose perturbed per limited dof, by up to ``EXAMPLE_SPREAD`` for the examples' 24 iterations and
``TEST_SPREAD`` for the tests' 40): one seed, as Newton's defaults (``sampler="none"``), converges there
for both solvers on all but a few problems in a thousand (``conftest.assert_gate_against_native``: at most one
chance miss per draw, the gate on the problems both solve).
"""

from __future__ import annotations

import inspect
import re

import newton
import newton.ik as nik
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, assert_gate_against_native, loaded

import newton_branch as br
from newton_branch import assets, registry
from newton_branch.adapters import ik

MODES = list(nik.IKJacobianType)
ROBOTS = ("fr3", "g1", "allegro", "h1")  # g1 and h1 with the robot table's free root
N_PROBLEMS = 4
# Newton's examples track a moving target, 24 iterations a frame from the last frame's solution; its tests
# take 40 iterations. The starts: within EXAMPLE_SPREAD of the target for the former (a frame's motion),
# TEST_SPREAD for the latter [rad or m per limited dof]. Measured on the H1 (12 end-effectors, 51 dofs),
# 288 problems: 24 iterations from 0.15 left 6 problems unconverged (> 1 mm) for both solvers, where float32
# rounding decides which trails (one such pair failed the gate in CI), from 0.05 none; 40 iterations from
# 0.3 left 2 and 1, from 0.2 none (a later CI draw found one: ours 1.2 mm off where native converged after its
# stale Jacobian, see conftest.assert_gate_against_native). A problem neither solver converges judges neither.
EXAMPLE_ITERATIONS, EXAMPLE_SPREAD = 24, 0.05
TEST_ITERATIONS, TEST_SPREAD = 40, 0.2
UR10_LINKS = ["wrist_3_link", "forearm_link"]


def _links(name):
    robot = loaded(name).articulation
    ee = assets.entry(name).end_effectors
    if ee:
        return list(ee)
    from newton_branch.apps.problems import default_end_effectors

    return [robot.short_name(b) for b in default_end_effectors(robot)]


def _limited(model):
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    coord = ik.dof_coordinates(model)
    return [(d, coord[d], lo[d], hi[d]) for d in range(model.joint_dof_count) if hi[d] - lo[d] < 1e5 and coord[d] >= 0]


def _random_pose(model, rng, n):
    """``(n, n_coords)``: the nominal pose with every limited dof uniform within its limits (within +-2 rad)."""
    q = np.tile(model.joint_q.numpy().astype(np.float32), (n, 1))
    for _, c, lo, hi in _limited(model):
        q[:, c] = rng.uniform(max(lo, -2.0), min(hi, 2.0), n)
    return q


def _problems(name, rng, n=N_PROBLEMS, spread=TEST_SPREAD):
    """Targets (FK of random poses within the limits) and start poses nearby (clipped to the limits)."""
    model = loaded(name).model
    links = _links(name)
    q_t = _random_pose(model, rng, n)
    robot = br.Articulation.from_newton(model)
    pose = ik.forward_kinematics(model, q_t)[:, [robot.body_index(link) for link in links]]
    q0 = q_t.copy()
    for _, c, lo, hi in _limited(model):
        q0[:, c] = np.clip(q_t[:, c] + rng.uniform(-spread, spread, n), lo, hi)
    return model, links, pose[..., :3].copy(), pose[..., 3:].copy(), q0


def _objectives(model, links, pos, rot):
    """Newton's objectives as its examples build them: per link a position and a rotation, then the joint limits."""
    return ik.make_objectives(model, links, pos, rot)


def _q(q0, mode):
    # Newton's tests hand autodiff solvers joint_q arrays that require gradients
    return wp.array(q0, dtype=wp.float32, requires_grad=mode is not nik.IKJacobianType.ANALYTIC)


# -- the forms of Newton's examples and tests, against native built with the same arguments -----------

FORMS = ["solver-keyword-examples", *(f"solver-positional-{m.value}" for m in MODES),
         *(f"optimizer-positional-{m.value}" for m in MODES), "optimizer-keyword"]


def _solve(form, name, model, objectives, q0, branch):
    """Construct as ``form`` says (``IKSolver``/``IKOptimizerLM`` or the branch class) and solve; returns
    ``(joint_q, costs)`` per problem."""
    n = q0.shape[0]
    kind, _, rest = form.partition("-")
    if kind == "solver":
        cls = ik.IKSolverBranch if branch else nik.IKSolver
        if rest == "keyword-examples":  # example_ik_franka.py / example_ik_h1.py, then step(..., iterations=self.ik_iters)
            mode = nik.IKJacobianType.ANALYTIC
            solver = cls(model=model, n_problems=n, objectives=objectives, lambda_initial=0.1, jacobian_mode=mode)
            iterations = EXAMPLE_ITERATIONS
        else:  # newton/tests/test_ik.py: IKSolver(model, n_problems, [objectives], lambda_initial=1e-3, jacobian_mode=mode)
            mode = nik.IKJacobianType(rest.split("-")[1])
            solver = cls(model, n, objectives, lambda_initial=1e-3, jacobian_mode=mode)
            iterations = TEST_ITERATIONS
        q = _q(q0, mode)
        solver.step(q, q, iterations=iterations, step_size=1.0)
        return q.numpy().copy(), ik.best_costs(solver)
    cls = ik.IKOptimizerBranch if branch else nik.IKOptimizerLM
    iterations = EXAMPLE_ITERATIONS
    if rest == "keyword":  # as IKSolver builds its IKOptimizerLM
        mode = nik.IKJacobianType.ANALYTIC
        opt = cls(model=model, n_batch=n, objectives=objectives, lambda_initial=0.1, jacobian_mode=mode, lambda_factor=2.0,
                  lambda_min=1e-5, lambda_max=1e10, rho_min=1e-3)
    else:  # every parameter positionally, in IKOptimizerLM's order
        mode = nik.IKJacobianType(rest.split("-")[1])
        opt = cls(model, n, objectives, 0.1, mode, 2.0, 1e-5, 1e10, 1e-3)
        iterations = TEST_ITERATIONS
    assert opt.jacobian_mode is mode and opt.lambda_factor == 2.0
    q = _q(q0, mode)
    opt.step(q, q, iterations=iterations)
    return q.numpy().copy(), opt.compute_costs(q).numpy().astype(np.float64)


@pytest.mark.slow
@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("name", ROBOTS)
def test_newton_forms_pass_the_gate_against_native(name, form, rng):
    spread = EXAMPLE_SPREAD if form in ("solver-keyword-examples", "optimizer-keyword") else TEST_SPREAD
    model, links, pos, rot, q0 = _problems(name, rng, spread=spread)
    results = {}
    for branch in (False, True):
        objectives = _objectives(model, links, pos, rot)  # each solver its own objects (they hold per-batch buffers)
        results[branch] = _solve(form, name, model, objectives, q0, branch)
    (q_b, c_b), (q_n, c_n) = results[True], results[False]
    assert np.all(np.isfinite(q_b))
    assert_gate_against_native(model, links, pos, rot, q_b, c_b, q_n, c_n)


# -- signatures and binding ---------------------------------------------------------------------------


def _params(fn):
    return [(p.name, p.kind, p.default) for p in inspect.signature(fn).parameters.values()]


def test_signatures_are_newtons_then_the_adapters_own():
    lm = _params(nik.IKOptimizerLM.__init__)
    assert _params(ik.IKOptimizerBranch.__init__)[: len(lm)] == lm
    own = [p[0] for p in _params(ik.IKOptimizerBranch.__init__)[len(lm):]]
    assert own == ["locked_joints", "order", "schedule", "schedule_options", "specialize", "tuning_cache", "compile"]
    solver = _params(nik.IKSolver.__init__)
    assert _params(ik.IKSolverBranch.__init__)[: len(solver)] == solver
    assert [p[0] for p in _params(ik.IKSolverBranch.__init__)[len(solver):]] == own
    assert _params(ik.IKSolverNative.__init__) == solver


def test_positional_arguments_bind_to_ikoptimizerlm_parameters(rng):
    """Each positional argument lands in the ``IKOptimizerLM`` parameter of its position (jacobian_mode
    fifth), as on native; the keyword-only ones stay keyword-only; keyword forms bind the same."""
    model, links, pos, rot, _ = _problems("fr3", rng, 2)
    args = (0.3, nik.IKJacobianType.MIXED, 3.0, 1e-4, 1e9, 2e-3)
    names = ("lambda_initial", "jacobian_mode", "lambda_factor", "lambda_min", "lambda_max", "rho_min")
    native = nik.IKOptimizerLM(model, 2, _objectives(model, links, pos, rot), *args)
    ours = ik.IKOptimizerBranch(model, 2, _objectives(model, links, pos, rot), *args, schedule="levels")
    keyword = ik.IKOptimizerBranch(model=model, n_batch=2, objectives=_objectives(model, links, pos, rot), schedule="levels",
                                   **dict(zip(names, args)))
    for name, value in zip(names, args):
        assert getattr(ours, name) == getattr(native, name) == getattr(keyword, name) == value, name
    assert ours.jacobian_mode is nik.IKJacobianType.MIXED and ours.n_batch == 2
    assert ik.IKOptimizerBranch(model, 2, _objectives(model, links, pos, rot), 0.1, "autodiff",
                                schedule="levels").jacobian_mode is nik.IKJacobianType.AUTODIFF
    problem_idx = wp.zeros(2, dtype=wp.int32)
    for cls in (nik.IKOptimizerLM, ik.IKOptimizerBranch):
        with pytest.raises(TypeError):
            cls(model, 2, _objectives(model, links, pos, rot), *args, problem_idx)  # problem_idx is keyword-only
    for cls in (nik.IKSolver, ik.IKSolverBranch, ik.IKSolverNative):
        with pytest.raises(TypeError):
            cls(model, 2, _objectives(model, links, pos, rot), "lm")  # optimizer is keyword-only


def test_every_jacobian_mode_runs_the_adapters_overrides(rng, monkeypatch):
    """Whatever ``jacobian_mode`` says, the iterates are the adapter's (no tape, no dense Jacobian, no
    native tiled solve): bit for bit the same in every mode."""
    model = loaded("ur10").model
    q_t = _random_pose(model, rng, 3)
    pose = ik.forward_kinematics(model, q_t)[:, [br.Articulation.from_newton(model).body_index(link) for link in UR10_LINKS]]
    q0 = _random_pose(model, rng, 3)
    out = {}
    for mode in MODES:
        opt = ik.IKOptimizerBranch(model, 3, ik.make_objectives(model, UR10_LINKS, pose[..., :3], pose[..., 3:]), 0.1, mode,
                                   schedule="levels")
        native_type = type(nik.IKOptimizerLM(model, 3, ik.make_objectives(model, UR10_LINKS, pose[..., :3], pose[..., 3:])))
        monkeypatch.setattr(native_type, "_solve_tiled", lambda *a, **k: pytest.fail("native _solve_tiled ran"))
        q = _q(q0, mode)
        opt.step(q, q, iterations=8)
        assert opt.tape is None and opt.jacobian_mode is mode
        out[mode] = q.numpy().copy()
    for mode in MODES:
        np.testing.assert_array_equal(out[mode], out[nik.IKJacobianType.ANALYTIC], err_msg=str(mode))
    assert not np.array_equal(out[nik.IKJacobianType.ANALYTIC], q0)


def test_no_dense_jacobian_and_newtons_paths_still_run(rng):
    """Reading ``jacobian`` raises, saying why, on the optimizer and through the solver; Newton's inherited
    code that takes ``self.jacobian`` (``_ctx_solver``, ``_compute_residuals``, ``compute_costs``) runs; the
    buffers Newton allocates are all there, with Newton's shapes, but the dense Jacobian."""
    model = loaded("ur10").model
    q_t = _random_pose(model, rng, 2)
    pose = ik.forward_kinematics(model, q_t)[:, [br.Articulation.from_newton(model).body_index(link) for link in UR10_LINKS]]

    def objectives():
        return ik.make_objectives(model, UR10_LINKS, pose[..., :3], pose[..., 3:])

    opt = ik.IKOptimizerBranch(model, 2, objectives(), schedule="levels")
    with pytest.raises(ik.NoDenseJacobianError, match="forms no dense Jacobian"):
        opt.jacobian  # noqa: B018
    assert isinstance(ik.NoDenseJacobianError(), AttributeError) and not hasattr(opt, "jacobian")
    solver = ik.IKSolverBranch(model, 2, objectives(), schedule="levels")
    with pytest.raises(ik.NoDenseJacobianError, match="forms no dense Jacobian"):
        solver.jacobian  # noqa: B018
    q = wp.array(_random_pose(model, rng, 2), dtype=wp.float32)
    ctx = opt._ctx_solver(q)
    assert ctx.jacobian_out is not None and ctx.motion_subspace is opt.joint_S_s
    native = nik.IKOptimizerLM(model, 2, objectives(), jacobian_mode=nik.IKJacobianType.ANALYTIC)
    np.testing.assert_allclose(opt._compute_residuals(q).numpy(), native._compute_residuals(q).numpy(), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(opt.compute_costs(q).numpy(), native.compute_costs(q).numpy(), rtol=1e-5)
    for name, value in vars(native).items():
        if name == "jacobian":
            continue
        assert name in vars(opt), name
        if isinstance(value, wp.array):
            got = vars(opt)[name]
            assert (got.shape, got.dtype) == (value.shape, value.dtype), name
    ours_s, native_s = ik.IKSolverBranch(model, 2, objectives(), sampler="uniform", n_seeds=3, schedule="levels"), \
        nik.IKSolver(model, 2, objectives(), sampler="uniform", n_seeds=3)
    assert set(vars(native_s)) <= set(vars(ours_s))


def test_registry_returns_the_classes():
    assert registry.get("ik", "branch") is ik.IKSolverBranch
    assert registry.get("ik", "native") is ik.IKSolverNative and issubclass(ik.IKSolverNative, nik.IKSolver)


# -- samplers -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sampler,n_seeds", [("none", 1), ("gauss", 3), ("roberts", 3), ("uniform", 3), (nik.IKSampler.UNIFORM, 2)])
def test_newtons_samplers_draw_as_in_iksolver(sampler, n_seeds, rng):
    model = loaded("ur10").model
    q_t = _random_pose(model, rng, 2)
    pose = ik.forward_kinematics(model, q_t)[:, [br.Articulation.from_newton(model).body_index(link) for link in UR10_LINKS]]
    q_in = wp.array(_random_pose(model, rng, 2), dtype=wp.float32)
    seed = int(rng.integers(1 << 30))
    drawn = {}
    for cls, extra in ((nik.IKSolver, {}), (ik.IKSolverBranch, {"schedule": "levels"}), (ik.IKSolverNative, {})):
        s = cls(model, 2, ik.make_objectives(model, UR10_LINKS, pose[..., :3], pose[..., 3:]), sampler=sampler, n_seeds=n_seeds,
                rng_seed=seed, noise_std=0.2, jacobian_mode="analytic", **extra)
        s.reset()
        s._sample(q_in)
        drawn[cls] = s.joint_q_expanded.numpy().copy()
        out = wp.zeros_like(q_in)
        s.step(q_in, out, iterations=4)
        assert np.all(np.isfinite(out.numpy())) and s.costs.shape == (2 * n_seeds,)
    np.testing.assert_array_equal(drawn[ik.IKSolverBranch], drawn[nik.IKSolver])
    np.testing.assert_array_equal(drawn[ik.IKSolverNative], drawn[nik.IKSolver])


def test_protocol_sampler_is_the_same_for_both_solvers(rng):
    """``sampler="protocol"``: seed 0 the input, the others uniform within the limits, the same draws for
    branch and native; IKSolver itself does not know it."""
    model = loaded("ur10").model
    q_t = _random_pose(model, rng, 2)
    pose = ik.forward_kinematics(model, q_t)[:, [br.Articulation.from_newton(model).body_index(link) for link in UR10_LINKS]]
    q_in = _random_pose(model, rng, 2)
    drawn = []
    for cls, extra in ((ik.IKSolverBranch, {"schedule": "levels"}), (ik.IKSolverNative, {})):
        s = cls(model, 2, ik.make_objectives(model, UR10_LINKS, pose[..., :3], pose[..., 3:]), sampler="protocol", n_seeds=17,
                rng_seed=5, **extra)
        s._sample(wp.array(q_in, dtype=wp.float32))
        drawn.append(s.joint_q_expanded.numpy().reshape(2, 17, -1).copy())
    np.testing.assert_array_equal(drawn[0], drawn[1])
    np.testing.assert_array_equal(drawn[0][:, 0], q_in)
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    assert np.all((drawn[0][:, 1:] >= lo) & (drawn[0][:, 1:] <= hi)) and np.unique(drawn[0][:, 1:, 0]).size == 32
    with pytest.raises(ValueError):
        nik.IKSolver(model, 2, ik.make_objectives(model, UR10_LINKS, pose[..., :3], pose[..., 3:]), sampler="protocol", n_seeds=17)


# -- joint_dof_mask ---------------------------------------------------------------------------------------


def _ur10_problem(rng, n=2):
    model = loaded("ur10").model
    q_t = _random_pose(model, rng, n)
    pose = ik.forward_kinematics(model, q_t)[:, [br.Articulation.from_newton(model).body_index(link) for link in UR10_LINKS]]
    return model, pose[..., :3].copy(), pose[..., 3:].copy(), _random_pose(model, rng, n)


def test_joint_dof_mask_holds_dofs_exactly_and_equals_locked_joints(rng):
    """Masked dofs get an exactly-zero update (their coordinates stay bit for bit); a mask equals
    ``locked_joints`` of the same joints, bit for bit; the two combine (the union is held)."""
    model, pos, rot, q0 = _ur10_problem(rng)
    mask_np = np.ones(model.joint_dof_count, bool)
    mask_np[[1, 4]] = False  # shoulder_lift_joint, wrist_2_joint
    mask = wp.array(mask_np, dtype=wp.bool)

    def run(**held):
        opt = ik.IKOptimizerBranch(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), 0.1, nik.IKJacobianType.ANALYTIC,
                                   schedule="levels", **held)
        q = wp.array(q0, dtype=wp.float32)
        opt.step(q, q, iterations=12)
        return opt, q.numpy().copy()

    opt, masked = run(joint_dof_mask=mask)
    assert np.all(opt.dq_dof.numpy()[:, ~mask_np] == 0.0) and np.any(opt.dq_dof.numpy()[:, mask_np] != 0.0)
    assert np.array_equal(masked[:, [1, 4]], q0[:, [1, 4]]) and not np.array_equal(masked, q0)
    assert opt.u.robot.n_dofs == 4 and list(opt.solved_dofs) == [0, 2, 3, 5]
    _, locked = run(locked_joints=["shoulder_lift_joint", "wrist_2_joint"])
    np.testing.assert_array_equal(masked, locked)
    one = wp.array(np.array([True, False, True, True, True, True]), dtype=wp.bool)
    _, combined = run(joint_dof_mask=one, locked_joints=["wrist_2_joint"])
    np.testing.assert_array_equal(combined, locked)
    # native, the same mask: the same held dofs, the same kind of answer
    native = nik.IKOptimizerLM(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), 0.1, nik.IKJacobianType.ANALYTIC,
                               joint_dof_mask=mask)
    q = wp.array(q0, dtype=wp.float32)
    native.step(q, q, iterations=12)
    assert np.array_equal(q.numpy()[:, [1, 4]], q0[:, [1, 4]])


def test_masks_and_locked_joints_combine_with_sampling_in_iksolverbranch(rng):
    """Unlike Newton's IKSolver (a mask only without sampling), IKSolverBranch samples with a mask and
    locked joints: the held coordinates are the input's in every seed and in the answer."""
    model, pos, rot, q0 = _ur10_problem(rng)
    mask_np = np.ones(model.joint_dof_count, bool)
    mask_np[1] = False
    mask = wp.array(mask_np, dtype=wp.bool)
    with pytest.raises(ValueError, match="sampler='none'"):
        nik.IKSolver(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), sampler="uniform", n_seeds=4, joint_dof_mask=mask)
    for sampler in ("gauss", "roberts", "uniform", "protocol"):
        s = ik.IKSolverBranch(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), sampler=sampler, n_seeds=4,
                              joint_dof_mask=mask, locked_joints=["wrist_2_joint"], schedule="levels")
        q_in = wp.array(q0, dtype=wp.float32)
        out = wp.zeros_like(q_in)
        s.step(q_in, out, iterations=6)
        expanded = s.joint_q_expanded.numpy()
        assert np.array_equal(expanded[:, [1, 4]], np.repeat(q0[:, [1, 4]], 4, axis=0)), sampler
        assert np.array_equal(out.numpy()[:, [1, 4]], q0[:, [1, 4]]), sampler
        assert np.unique(expanded[:, 0]).size > 2, sampler  # the other joints were sampled


def test_the_ik_setup_is_checked_once_and_handed_down(rng, monkeypatch):
    """``IKSolverBranch`` checks its objectives, mask and locked joints once (``IKSetup``) and hands the frozen
    set-up to its optimizer, which checks nothing again; an ``IKOptimizerBranch`` built with Newton's
    signature builds its own, and one beside its own mask or locked joints is refused."""
    from newton_branch.adapters.ik import setup as ik_setup

    model, pos, rot, _ = _ur10_problem(rng)
    mask = wp.array(np.array([True, False, True, True, True, True]), dtype=wp.bool)
    calls = []
    checked = ik_setup.validate_objectives
    monkeypatch.setattr(ik_setup, "validate_objectives", lambda *a: (calls.append(1), checked(*a)))
    s = ik.IKSolverBranch(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), sampler="uniform", n_seeds=2,
                          joint_dof_mask=mask, locked_joints=["wrist_2_joint"], schedule="levels")
    assert len(calls) == 1 and s._impl.setup is not None and isinstance(s._impl.setup, ik.IKSetup)
    setup = s._impl.setup
    assert list(setup.solved_dofs) == [0, 2, 3, 5] and setup.joint_dof_mask is mask and setup.locked_bodies == s._impl.locked_bodies
    assert not setup.held.flags.writeable and list(setup) == list(setup.objectives) and len(setup) == len(s.objectives)
    with pytest.raises(AttributeError):
        setup.held = None  # frozen
    direct = ik.IKOptimizerBranch(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), joint_dof_mask=mask, schedule="levels")
    assert len(calls) == 2 and list(direct.solved_dofs) == [0, 2, 3, 4, 5]
    with pytest.raises(ValueError, match="an IKSetup carries its model, joint_dof_mask and locked_joints"):
        ik.IKOptimizerBranch(model, 2, setup, joint_dof_mask=mask, schedule="levels")


def test_a_masked_free_root_keeps_its_pose_under_newtons_samplers(rng):
    """G1: a free root masked whole stays at the input (Newton's uniform sampler would set its quaternion
    to zero), with exactly-zero updates on its dofs; a partial mask of it is refused, naming the joint."""
    model = loaded("g1").model
    links = _links("g1")
    q_t = _random_pose(model, rng, 2)
    pose = ik.forward_kinematics(model, q_t)[:, [br.Articulation.from_newton(model).body_index(link) for link in links]]
    mask_np = np.ones(model.joint_dof_count, bool)
    mask_np[:6] = False  # the pelvis' free joint: 6 dofs, 7 coordinates
    s = ik.IKSolverBranch(model, 2, ik.make_objectives(model, links, pose[..., :3], pose[..., 3:]), sampler="uniform", n_seeds=3,
                          joint_dof_mask=wp.array(mask_np, dtype=wp.bool), schedule="levels")
    q0 = _random_pose(model, rng, 2)
    q_in = wp.array(q0, dtype=wp.float32)
    out = wp.zeros_like(q_in)
    s.step(q_in, out, iterations=4)
    assert np.array_equal(s.joint_q_expanded.numpy()[:, :7], np.repeat(q0[:, :7], 3, axis=0))
    assert np.all(s.dq_dof.numpy()[:, :6] == 0.0)
    np.testing.assert_allclose(out.numpy()[:, :7], q0[:, :7], atol=1e-6)  # Newton's test: up to quaternion renormalization
    partial = mask_np.copy()
    partial[3:6] = True  # the linear dofs held, the angular ones free
    robot = br.Articulation.from_newton(model)
    root = robot.joint_names[next(b for b in range(robot.n_bodies) if robot.joint_types[b] == "free")]
    for cls in (ik.IKSolverBranch, ik.IKOptimizerBranch):
        with pytest.raises(ValueError, match=rf"joint_dof_mask holds dofs \[0, 1, 2\] of joint '{re.escape(root)}' \(free\)"):
            cls(model, 2, ik.make_objectives(model, links, pose[..., :3], pose[..., 3:]), joint_dof_mask=wp.array(partial, dtype=wp.bool))


def _single_d6(device):
    """newton/tests/test_ik.py's one-link D6 model (3 linear, 3 angular axes)."""
    builder = newton.ModelBuilder()
    cfg = newton.ModelBuilder.JointDofConfig
    link = builder.add_link(xform=wp.transform_identity(), mass=1.0)
    joint = builder.add_joint_d6(parent=-1, child=link,
                                 linear_axes=[cfg(axis=newton.Axis.X), cfg(axis=newton.Axis.Y), cfg(axis=newton.Axis.Z)],
                                 angular_axes=[cfg(axis=[1, 0, 0]), cfg(axis=[0, 1, 0]), cfg(axis=[0, 0, 1])],
                                 parent_xform=wp.transform_identity(), child_xform=wp.transform_identity())
    builder.add_articulation([joint])
    return builder.finalize(device=device, requires_grad=True)


def test_a_d6_joint_masks_per_axis(rng):
    """A D6 joint may be masked axis by axis (Newton allows it): the held axes get exactly-zero updates
    and keep their coordinates; the free axes reach what native reaches with the same mask."""
    model = _single_d6(DEVICE)
    n = 2
    target_pos = rng.uniform(-0.5, 0.5, (n, 1, 3)).astype(np.float32)
    axis = rng.standard_normal((n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0.2, 0.6, (n, 1))
    target_rot = np.concatenate([axis * np.sin(angle / 2), np.cos(angle / 2)], axis=1).astype(np.float32)[:, None]
    mask_np = np.array([True, False, True, True, True, False])  # hold linear y and angular z
    q0 = np.zeros((n, model.joint_coord_count), np.float32)
    q0[:, [1, 5]] = rng.uniform(-0.3, 0.3, (n, 2))
    results = []
    for cls, extra in ((ik.IKOptimizerBranch, {"schedule": "levels"}), (nik.IKOptimizerLM, {})):
        objectives = ik.make_objectives(model, [0], target_pos, target_rot, limit_weight=None)
        opt = cls(model, n, objectives, 0.1, nik.IKJacobianType.ANALYTIC, joint_dof_mask=wp.array(mask_np, dtype=wp.bool, device=model.device),
                  **extra)
        q = wp.array(q0, dtype=wp.float32, device=model.device)
        opt.step(q, q, iterations=30)
        got = q.numpy()
        assert np.array_equal(got[:, [1, 5]], q0[:, [1, 5]]) and np.all(opt.dq_dof.numpy()[:, ~mask_np] == 0.0), cls
        assert not np.array_equal(got[:, [0, 2, 3, 4]], q0[:, [0, 2, 3, 4]])
        results.append((got, opt.compute_costs(q).numpy().astype(np.float64)))
    (q_b, c_b), (q_n, c_n) = results
    assert_gate_against_native(model, [0], target_pos, target_rot, q_b, c_b, q_n, c_n, chance_misses=None)


# -- bad input ----------------------------------------------------------------------------------------------


def test_bad_input_fails_before_any_launch(rng, monkeypatch):
    model, pos, rot, _ = _ur10_problem(rng)
    good = ik.make_objectives(model, UR10_LINKS, pos, rot)
    short = wp.array(np.ones(5, bool), dtype=wp.bool)
    ints = wp.array(np.ones(6, np.int32), dtype=wp.int32)
    g1 = loaded("g1").model
    g1_objectives = ik.make_objectives(g1, _links("g1")[:1], np.zeros((2, 1, 3), np.float32))
    partial = wp.array(np.r_[np.zeros(3, bool), np.ones(g1.joint_dof_count - 3, bool)], dtype=wp.bool)

    def refuse(*a, **k):
        raise AssertionError("a kernel was launched")

    for name in ("launch", "launch_tiled"):
        monkeypatch.setattr(wp, name, refuse)
    cases = [
        (ValueError, r"IKSolverBranch: sampler 'sobol'; choose one of 'none', 'gauss', 'roberts', 'uniform', 'protocol' \(newton.ik.IKSampler\)",
         lambda: ik.IKSolverBranch(model, 2, good, sampler="sobol")),
        (ValueError, r"IKSolverNative: sampler 'sobol'", lambda: ik.IKSolverNative(model, 2, good, sampler="sobol")),
        (NotImplementedError, r"optimizer 'lbfgs' is not supported.*optimizer='lm'",
         lambda: ik.IKSolverBranch(model, 2, good, optimizer="lbfgs")),
        (NotImplementedError, r"optimizer 'lbfgs'", lambda: ik.IKSolverBranch(model, 2, good, optimizer=nik.IKOptimizer.LBFGS)),
        (ValueError, r"optimizer 'bfgs'", lambda: ik.IKSolverBranch(model, 2, good, optimizer="bfgs")),
        (ValueError, r"joint_dof_mask has shape \(5,\); it must be \[joint_dof_count\] = \[6\]",
         lambda: ik.IKSolverBranch(model, 2, good, joint_dof_mask=short)),
        (ValueError, r"IKOptimizerBranch: joint_dof_mask has shape \(5,\)", lambda: ik.IKOptimizerBranch(model, 2, good, joint_dof_mask=short)),
        (ValueError, r"joint_dof_mask has dtype int32; it must be wp.bool", lambda: ik.IKSolverBranch(model, 2, good, joint_dof_mask=ints)),
        (ValueError, r"joint_dof_mask must be a wp.array", lambda: ik.IKOptimizerBranch(model, 2, good, joint_dof_mask=np.ones(6, bool))),
        (ValueError, r"joint_dof_mask holds dofs \[0, 1, 2\] of joint .*\(free\)",
         lambda: ik.IKSolverBranch(g1, 2, g1_objectives, joint_dof_mask=partial)),
        (ValueError, r"jacobian_mode 'numeric'; choose one of 'autodiff', 'analytic', 'mixed' \(newton.ik.IKJacobianType\)",
         lambda: ik.IKSolverBranch(model, 2, good, jacobian_mode="numeric")),
        (ValueError, r"IKOptimizerBranch: jacobian_mode 'numeric'", lambda: ik.IKOptimizerBranch(model, 2, good, 0.1, "numeric")),
        (ValueError, r"sampler 'none' requires n_seeds == 1\nIKSolverBranch: got n_seeds=3", lambda: ik.IKSolverBranch(model, 2, good, n_seeds=3)),
        (ValueError, r"n_seeds must be an int >= 1, got 0", lambda: ik.IKSolverBranch(model, 2, good, sampler="uniform", n_seeds=0)),
        (ValueError, r"every dof is held", lambda: ik.IKOptimizerBranch(model, 2, good, joint_dof_mask=wp.zeros(6, dtype=wp.bool))),
        (ValueError, r"locked joint 'nope' does not exist", lambda: ik.IKSolverBranch(model, 2, good, sampler="uniform", n_seeds=2,
                                                                                   locked_joints=["nope"])),
        (TypeError, r"unexpected keyword argument 'starts'", lambda: ik.IKSolverBranch(model, 2, good, starts=17)),
    ]
    for error, message, build in cases:
        with pytest.raises(error, match=message):
            build()


def _raised(cls, *args, **kwargs) -> BaseException:
    try:
        cls(*args, **kwargs)
    except Exception as exc:  # noqa: BLE001 - any type: the test compares them
        return exc
    raise AssertionError(f"{cls.__name__} raised nothing")


def test_bad_input_raises_what_newton_raises(rng, monkeypatch):
    """A drop-in raises Newton's exception for the bad inputs Newton also checks: the same type and the
    exact message (code and tests written for Newton match on it: newton/tests/test_ik.py looks for
    "dtype wp.bool"), with the adapter's detail in a note (PEP 678) naming the class and what was given."""
    import sys

    model, pos, rot, _ = _ur10_problem(rng)
    good = ik.make_objectives(model, UR10_LINKS, pos, rot)
    g1 = loaded("g1").model
    g1_objectives = ik.make_objectives(g1, _links("g1")[:1], np.zeros((2, 1, 3), np.float32))
    partial = wp.array(np.r_[np.zeros(3, bool), np.ones(g1.joint_dof_count - 3, bool)], dtype=wp.bool)
    masks = {"dtype": wp.array(np.ones(6, np.int32), dtype=wp.int32), "shape": wp.array(np.ones(5, bool), dtype=wp.bool)}
    cases = [  # (Newton's class, ours, model, objectives, keywords)
        *((nik.IKSolver, ik.IKSolverBranch, model, good, {"joint_dof_mask": m}) for m in masks.values()),
        *((nik.IKOptimizerLM, ik.IKOptimizerBranch, model, good, {"joint_dof_mask": m}) for m in masks.values()),
        (nik.IKSolver, ik.IKSolverBranch, g1, g1_objectives, {"joint_dof_mask": partial}),
        (nik.IKOptimizerLM, ik.IKOptimizerBranch, g1, g1_objectives, {"joint_dof_mask": partial}),
        (nik.IKSolver, ik.IKSolverBranch, model, good, {"sampler": "sobol"}),
        (nik.IKSolver, ik.IKSolverNative, model, good, {"sampler": "sobol"}),
        (nik.IKSolver, ik.IKSolverBranch, model, good, {"optimizer": "bfgs"}),
        (nik.IKSolver, ik.IKSolverBranch, model, good, {"jacobian_mode": "numeric"}),
        (nik.IKSolver, ik.IKSolverBranch, model, good, {"sampler": "uniform", "n_seeds": 0}),
        (nik.IKSolver, ik.IKSolverBranch, model, good, {"n_seeds": 3}),
    ]

    def refuse(*a, **k):
        raise AssertionError("a kernel was launched")

    for name in ("launch", "launch_tiled"):
        monkeypatch.setattr(wp, name, refuse)
    seen = set()
    for theirs, ours, m, objectives, kwargs in cases:
        expected, got = _raised(theirs, m, 2, objectives, **kwargs), _raised(ours, m, 2, objectives, **kwargs)
        assert (type(got), str(got)) == (type(expected), str(expected)), (ours.__name__, kwargs)
        seen.add(str(got))
        if sys.version_info >= (3, 11):
            assert got.__notes__ and got.__notes__[0].startswith(f"{ours.__name__}: "), (ours.__name__, kwargs)
    assert "joint_dof_mask must have dtype wp.bool" in seen and "n_seeds must be >= 1" in seen
    assert any(t.startswith("joint_dof_mask partially masks joint 0 (FREE)") for t in seen), seen
