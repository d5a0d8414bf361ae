"""``IKObjectiveGravityTorque`` against independent computations, on the test device.

* Its torques equal MuJoCo's ``mj_rne`` at zero velocity and acceleration (float64) and Newton's own
  inverse dynamics (``eval_inverse_dynamics_passive``) on the UR10, the FR3 and the G1 (free root, a random
  root orientation).
* Its analytic Jacobian equals float64 central differences of MuJoCo's torques (UR10, FR3), Warp's automatic
  differentiation through Newton's kinematics and float32 differences through Newton's step integration (G1,
  root columns included).
* A nonlinear trajectory problem (a planar two-link arm: tip targets, gravity torques, smoothness) solved by
  ``TrajectoryIKDense`` and ``TrajectoryIKBranch`` is the float64 optimum of the closed-form problem.
"""

from __future__ import annotations

import newton
import newton.ik as nik
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, loaded
from test_trajectory import EVERY_BRANCH, FAST_BRANCH, kind_id, make

from newton_branch.adapters import trajectory as tj
from newton_branch.apps.robots import robot_xml

ROBOTS = ("ur10", "fr3", "g1_mjcf")


def random_q(model, rng, n, free_root=False):
    """``(n, C)``: the nominal pose, every one-coordinate joint moved by up to 0.8 rad; a free root placed and
    turned at random."""
    q = np.tile(model.joint_q.numpy(), (n, 1)).astype(np.float32)
    coords = tj.scalar_dof_coordinates(model)
    c = coords[coords >= 0]
    q[:, c] += rng.uniform(-0.8, 0.8, (n, len(c)))
    if free_root:
        quat = rng.standard_normal((n, 4))
        q[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
        q[:, 0:3] = rng.uniform(-1.0, 1.0, (n, 3))
    return q


class MuJoCo:
    """The same robot file in MuJoCo (float64): ``torques(q)`` is ``mj_rne`` at zero ``qvel`` and ``qacc``
    on Newton's scalar dofs (joints matched by name), ``q`` Newton coordinates."""

    def __init__(self, name):
        import mujoco

        self.mujoco, self.robot = mujoco, loaded(name)
        self.m = mujoco.MjModel.from_xml_string(robot_xml(self.robot.path)[0])
        self.d = mujoco.MjData(self.m)
        full = self.robot.articulation
        self.coords = tj.scalar_dof_coordinates(self.robot.model)
        self.joints = [(full.dof_start[b], self.m.joint(full.joint_names[b].rsplit("/", 1)[-1])) for b in range(full.n_bodies)
                       if full.dof_width[b] == 1]
        free = [j for j in range(self.m.njnt) if self.m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        self.free = int(self.m.jnt_qposadr[free[0]]) if free else None

    def torques(self, q) -> np.ndarray:
        q = np.asarray(q, np.float64)
        for d, joint in self.joints:
            self.d.qpos[joint.qposadr[0]] = q[self.coords[d]]
        if self.free is not None:
            a = self.free
            self.d.qpos[a : a + 3] = q[0:3]
            self.d.qpos[a + 3 : a + 7] = [q[6], q[3], q[4], q[5]]  # MuJoCo: w, x, y, z
        self.d.qvel[:] = 0.0
        self.d.qacc[:] = 0.0
        self.mujoco.mj_forward(self.m, self.d)
        bias = np.zeros(self.m.nv)
        self.mujoco.mj_rne(self.m, self.d, 0, bias)
        out = np.zeros(self.robot.model.joint_dof_count)
        for d, joint in self.joints:
            out[d] = bias[joint.dofadr[0]]
        return out


@pytest.mark.parametrize("name", ROBOTS)
def test_torques_match_mujoco_and_newtons_inverse_dynamics(name, rng):
    model = loaded(name).model
    q = random_q(model, rng, 3, free_root=name == "g1_mjcf")
    got = tj.gravity_torques(model, q)
    scalar = tj.scalar_dof_coordinates(model) >= 0
    mj = MuJoCo(name)
    state = model.state()
    for i in range(len(q)):
        want = mj.torques(q[i])
        scale = np.abs(want).max()
        np.testing.assert_allclose(got[i][scalar], want[scalar], rtol=1e-5, atol=1e-6 * scale, err_msg=f"{name}: against mj_rne")
        state.joint_q.assign(q[i])
        newton.eval_fk(model, state.joint_q, state.joint_qd, state)
        newton_g = wp.zeros(model.joint_dof_count, dtype=wp.float32, device=model.device)
        newton.eval_inverse_dynamics_passive(model, state, gravity_force=newton_g)
        np.testing.assert_allclose(got[i][scalar], newton_g.numpy()[scalar], rtol=1e-5, atol=1e-6 * scale, err_msg=f"{name}: against Newton")
        assert np.all(got[i][~scalar] == 0.0), "the free root carries no residual"
        assert scale > 1.0, "a pose that holds torques at all"


def jacobian(model, q, mode=nik.IKJacobianType.ANALYTIC, weight=1.0):
    """``(residuals (n, D), jacobian (n, D, D))`` of the objective through ``IKOptimizerLM`` in ``mode``."""
    obj = tj.IKObjectiveGravityTorque(model, weight=weight)
    opt = nik.IKOptimizerLM(model, len(q), [obj], jacobian_mode=mode)
    qa = wp.array(q, dtype=wp.float32, device=model.device)
    opt._compute_residuals(qa)
    opt._jacobian_at(opt._ctx_solver(qa))
    return opt.residuals.numpy().copy(), opt.jacobian.numpy().copy(), opt


@pytest.mark.parametrize("name", ("ur10", "fr3"))
def test_jacobian_matches_float64_differences_of_mujoco(name, rng):
    """Fixed base: every column is a scalar dof, so ``dg/dq`` is MuJoCo's torques differenced in float64."""
    model = loaded(name).model
    q = random_q(model, rng, 2)
    _, J, _ = jacobian(model, q)
    mj, coords, h = MuJoCo(name), tj.scalar_dof_coordinates(model), 1e-6
    for i in range(len(q)):
        fd = np.zeros_like(J[i], dtype=np.float64)
        for k in np.flatnonzero(coords >= 0):
            up, down = q[i].astype(np.float64), q[i].astype(np.float64)
            up[coords[k]] += h
            down[coords[k]] -= h
            fd[:, k] = (mj.torques(up) - mj.torques(down)) / (2 * h)
        np.testing.assert_allclose(J[i], fd, rtol=1e-4, atol=1e-5 * np.abs(fd).max(), err_msg=f"{name}: dg/dq against MuJoCo")


def test_jacobian_of_a_free_root_robot_matches_autodiff_and_differences(rng):
    """G1 (free root at a random orientation): the analytic Jacobian equals Warp's autodiff through Newton's
    kinematics, and central float32 differences through Newton's step integration (``h = 1e-2``, the root's
    six columns included)."""
    model = loaded("g1").model
    q = random_q(model, rng, 2, free_root=True)
    r, J, opt = jacobian(model, q)
    _, J_ad, _ = jacobian(model, q, nik.IKJacobianType.AUTODIFF)
    scale = np.abs(J).max()
    np.testing.assert_allclose(J, J_ad, rtol=1e-4, atol=1e-5 * scale, err_msg="analytic against autodiff")
    qa, h, D = wp.array(q, dtype=wp.float32, device=model.device), 1e-2, model.joint_dof_count
    fd = np.zeros_like(J)
    for k in range(D):
        rs = []
        for sign in (1.0, -1.0):
            dq = np.zeros((len(q), D), np.float32)
            dq[:, k] = sign * h
            moved = wp.zeros_like(qa)
            opt._integrate_dq(qa, dq_in=wp.array(dq, dtype=wp.float32, device=model.device), joint_q_out=moved, joint_qd_out=opt.qd_zero)
            rs.append(opt._compute_residuals(moved).numpy().copy())
        fd[:, :, k] = (rs[0] - rs[1]) / (2 * h)
    np.testing.assert_allclose(J, fd, atol=2e-3 * scale, err_msg="analytic against differences")
    assert np.abs(J[:, :, 3:6]).max() > 0.1 * scale, "turning the root changes the torques"


L1, LC1, LC2, L2, M1, M2 = 0.6, 0.3, 0.25, 0.5, 2.0, 1.5  # the planar arm [m, kg]
W_TIP, W_G, W_V, W_A, DT, G = 1.0, 0.004, 0.02, 0.0005, 1.0 / 30.0, 9.81


def planar_arm():
    """Two revolute joints about +y (gravity -z): links of length ``L1`` (COM at ``LC1``) and ``L2`` (COM at
    ``LC2``); the tip is ``(L2, 0, 0)`` in the second link."""
    builder = newton.ModelBuilder()
    inertia = wp.mat33(0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.01)
    a = builder.add_link(xform=wp.transform_identity(), com=wp.vec3(LC1, 0.0, 0.0), inertia=inertia, mass=M1)
    b = builder.add_link(xform=wp.transform((L1, 0.0, 0.0), wp.quat_identity()), com=wp.vec3(LC2, 0.0, 0.0), inertia=inertia, mass=M2)
    j0 = builder.add_joint_revolute(-1, a, axis=(0.0, 1.0, 0.0), limit_lower=-10.0, limit_upper=10.0)
    j1 = builder.add_joint_revolute(a, b, parent_xform=wp.transform((L1, 0.0, 0.0), wp.quat_identity()), axis=(0.0, 1.0, 0.0),
                                    limit_lower=-10.0, limit_upper=10.0)
    builder.add_articulation([j0, j1])
    return builder.finalize(device=DEVICE)


def arm_residuals(theta, targets, w_g=W_G):
    """The closed-form residuals of one trajectory ``theta (n, 2)`` (float64): tip position (x, z) against
    ``targets (n, 2)``, the gravity torques ``g = dU/dtheta`` per frame, velocity and acceleration smoothness."""
    t1, t12 = theta[:, 0], theta[:, 0] + theta[:, 1]
    tip = np.stack([L1 * np.cos(t1) + L2 * np.cos(t12), -(L1 * np.sin(t1) + L2 * np.sin(t12))], axis=1)
    g1 = -G * (M1 * LC1 * np.cos(t1) + M2 * (L1 * np.cos(t1) + LC2 * np.cos(t12)))
    g2 = -G * M2 * LC2 * np.cos(t12)
    vel = np.diff(theta, axis=0) / DT
    acc = np.diff(theta, n=2, axis=0) / DT**2
    return np.concatenate([(W_TIP * (tip - targets)).ravel(), w_g * g1, w_g * g2, (W_V * vel).ravel(), (W_A * acc).ravel()])


def refine(theta0, targets, fixed=(0,), w_g=W_G):
    """Gauss-Newton in float64 from ``theta0`` on the free frames (Jacobian by central differences) to a
    stationary point: ``(theta, gradient norm)``."""
    free = np.array([t not in fixed for t in range(len(theta0))])
    x = theta0.astype(np.float64).copy()
    for _ in range(50):
        r = arm_residuals(x, targets, w_g)
        J = np.zeros((len(r), int(free.sum()) * 2))
        for c, (t, d) in enumerate((t, d) for t in np.flatnonzero(free) for d in range(2)):
            up, down = x.copy(), x.copy()
            up[t, d] += 1e-6
            down[t, d] -= 1e-6
            J[:, c] = (arm_residuals(up, targets, w_g) - arm_residuals(down, targets, w_g)) / 2e-6
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        x[free] += step.reshape(-1, 2)
        if np.abs(step).max() < 1e-12:
            break
    return x, np.linalg.norm(J.T @ arm_residuals(x, targets, w_g))


def _gravity_sensitive_paths(rng, P: int, T: int, margin: float = 3e-4, tries: int = 20):
    """``P`` joint paths of ``T`` frames and their tip targets, drawn (from ``rng``) until the float64 optimum of
    every problem moves by more than ``margin`` [rad] when the gravity term is dropped: otherwise a solve that
    ignored gravity would land within the test's 1e-4 too, and the test could not fail for that reason."""
    for _ in range(tries):
        # hanging, the elbow folded: a straight arm is singular, and float32 costs resolve a soft optimum only to ~1e-4
        elbow = rng.choice([-2.0, 2.0], (P, 1, 1)) * [0.0, 1.0]
        path = np.cumsum(rng.normal(0.0, 0.02, (P, T, 2)), axis=1) + rng.uniform(-0.4, 0.4, (P, 1, 2)) + [np.pi / 2, 0.0] + elbow
        t1, t12 = path[..., 0], path.sum(axis=-1)
        tips = np.stack([L1 * np.cos(t1) + L2 * np.cos(t12), -(L1 * np.sin(t1) + L2 * np.sin(t12))], axis=-1)
        start = np.repeat(path[:, :1], T, axis=1)
        if all(np.abs(refine(start[p], tips[p])[0] - refine(start[p], tips[p], w_g=0.0)[0]).max() > margin for p in range(P)):
            return path, tips
    raise AssertionError(f"no draw in {tries} moved every optimum past {margin} with gravity: the test's weights are off")


@pytest.mark.parametrize("kind", ["dense", *FAST_BRANCH, *[pytest.param(k, marks=pytest.mark.slow) for k in EVERY_BRANCH if k not in FAST_BRANCH]],
                         ids=kind_id)
def test_a_nonlinear_gravity_problem_lands_on_its_float64_optimum(kind, rng):
    """The planar arm over 11 frames (2 problems, frame 0 fixed) tracking reachable tip targets, with
    gravity torques weighted to compete with them: the 32-iteration solve is a stationary point of the
    closed-form float64 problem within 1e-4 (float64 Gauss-Newton from it moves it less)."""
    model = planar_arm()
    P, T = 2, 11
    path, tips = _gravity_sensitive_paths(rng, P, T)
    targets = np.zeros((P * T, 3), np.float32)
    targets[:, [0, 2]] = tips.reshape(P * T, 2)
    objs = [nik.IKObjectivePosition(1, wp.vec3(L2, 0.0, 0.0), wp.array(targets, dtype=wp.vec3, device=DEVICE), weight=W_TIP),
            tj.IKObjectiveGravityTorque(model, weight=W_G), tj.IKObjectiveSmoothness(model, 1, dt=DT, weight=W_V),
            tj.IKObjectiveSmoothness(model, 2, dt=DT, weight=W_A)]
    q_in = np.repeat(path[:, :1], T, axis=1).reshape(P * T, 2).astype(np.float32)  # frame 0 on the path, held
    opt = make(kind, model, T, objs, P)
    out = wp.zeros((P * T, 2), dtype=wp.float32, device=DEVICE)
    opt.step(wp.array(q_in, dtype=wp.float32, device=DEVICE), out, iterations=32)
    got = out.numpy().reshape(P, T, 2)
    for p in range(P):
        want, grad = refine(got[p], tips[p])
        assert grad < 1e-8, f"problem {p}: float64 Gauss-Newton did not converge (gradient {grad:.2g})"
        np.testing.assert_allclose(got[p], want, atol=1e-4, err_msg=f"{kind_id(kind)} problem {p}: not the float64 optimum")
        without, _ = refine(got[p], tips[p], w_g=0.0)
        assert np.abs(without - want).max() > 2e-4, "the gravity term must move the optimum past the tolerance"
    np.testing.assert_allclose(opt.compute_costs(out).numpy(), [np.sum(arm_residuals(got[p], tips[p]) ** 2) for p in range(P)], rtol=1e-4)
