"""``IKObjectiveGravityTorque``: the joint torques that hold each frame's pose against gravity, squared.

The torques are Newton's inverse dynamics at zero joint velocity and acceleration, ``g(q) = dU/dq``
(``newton.eval_inverse_dynamics_passive``'s ``gravity_force``; MuJoCo's ``qfrc_bias`` at ``qvel = 0``),
per row in the composite-body form: for the dof ``j`` of a revolute or prismatic joint with world motion
``S_j = (v_j, w_j)`` (Newton's twist: ``v`` at the world origin) moving the subtree of bodies ``b``,

    g_j = -S_j . (M_j g, C_j x g),   M_j = sum_b m_b,   C_j = sum_b m_b c_b   (c_b: the body's world COM).

Analytic Jacobian from Newton's motion subspace: for a dof ``k`` above ``j`` (subtree and ``S_j`` move
rigidly) ``dg_j/dq_k = S_j . (M_j h, C_j x h)``, ``h = w_k x g``; for ``k = j`` or below it
``dg_j/dq_k = -w_j . ((M_k v_k + w_k x C_k) x g)``; else 0. Checked on the UR10, FR3 and G1 (free root)
against MuJoCo's ``mj_rne``, Newton's inverse dynamics and autodiff (``tests/test_trajectory_gravity.py``).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from newton_branch.newton_ik._newton import IKJacobianType, IKObjective, JointType
from newton_branch.newton_ik.model import forward_kinematics

from .objectives import check_weight

NONE, REVOLUTE, PRISMATIC = 0, 1, 2  # per dof: which formula its row takes (NONE: no residual)
NO_RELATION, ABOVE, WITHIN = 0, 1, 2  # dof k relative to the row's dof j: k's joint above j's, or j's joint or below


@wp.func
def _dof_motion(kind: int, axis: wp.vec3, X_pa: wp.transform) -> wp.spatial_vector:
    """The world twist of a unit velocity of a revolute or prismatic dof with ``axis`` in its parent anchor ``X_pa``."""
    a = wp.quat_rotate(wp.transform_get_rotation(X_pa), axis)
    if kind == PRISMATIC:
        return wp.spatial_vector(a, wp.vec3())
    return wp.spatial_vector(wp.cross(wp.transform_get_translation(X_pa), a), a)


@wp.func
def _subtree_moment(body_q: wp.array2d(dtype=wp.transform), row: int, first: int, last: int, bodies: wp.array(dtype=wp.int32),
                    body_com: wp.array(dtype=wp.vec3), body_mass: wp.array(dtype=wp.float32)) -> wp.vec3:
    """``sum_b m_b c_b`` over ``bodies[first:last]`` [kg m]."""
    c = wp.vec3()
    for i in range(first, last):
        b = bodies[i]
        c += body_mass[b] * wp.transform_point(body_q[row, b], body_com[b])
    return c


@wp.kernel
def gravity_residuals(body_q: wp.array2d(dtype=wp.transform), kind: wp.array(dtype=wp.int32), axis: wp.array(dtype=wp.vec3),
                      parent: wp.array(dtype=wp.int32), X_p: wp.array(dtype=wp.transform), subtree_start: wp.array(dtype=wp.int32),
                      subtree_bodies: wp.array(dtype=wp.int32), body_com: wp.array(dtype=wp.vec3), body_mass: wp.array(dtype=wp.float32),
                      subtree_mass: wp.array(dtype=wp.float32), gravity: wp.vec3, weight: float, start_idx: int,
                      residuals: wp.array2d(dtype=wp.float32)):
    """``residuals[row, start_idx + j] = weight g_j`` for the dofs of revolute and prismatic joints."""
    row, j = wp.tid()
    k = kind[j]
    if k == NONE:
        return
    X = X_p[j]
    if parent[j] >= 0:
        X = body_q[row, parent[j]] * X
    S = _dof_motion(k, axis[j], X)
    C = _subtree_moment(body_q, row, subtree_start[j], subtree_start[j + 1], subtree_bodies, body_com, body_mass)
    tau = wp.dot(wp.spatial_top(S), subtree_mass[j] * gravity) + wp.dot(wp.spatial_bottom(S), wp.cross(C, gravity))
    residuals[row, start_idx + j] = -weight * tau


@wp.kernel
def subtree_moments(body_q: wp.array2d(dtype=wp.transform), subtree_start: wp.array(dtype=wp.int32), subtree_bodies: wp.array(dtype=wp.int32),
                    body_com: wp.array(dtype=wp.vec3), body_mass: wp.array(dtype=wp.float32), out: wp.array2d(dtype=wp.vec3)):
    """``out[row, d]``: ``C`` of the subtree dof ``d`` moves."""
    row, d = wp.tid()
    out[row, d] = _subtree_moment(body_q, row, subtree_start[d], subtree_start[d + 1], subtree_bodies, body_com, body_mass)


@wp.kernel
def gravity_jacobian(joint_S_s: wp.array2d(dtype=wp.spatial_vector), moment: wp.array2d(dtype=wp.vec3), relation: wp.array2d(dtype=wp.int32),
                     subtree_mass: wp.array(dtype=wp.float32), gravity: wp.vec3, weight: float, start_idx: int,
                     jacobian: wp.array3d(dtype=wp.float32)):
    """``jacobian[row, start_idx + j, k] = weight dg_j/dq_k`` (the module docstring's two cases)."""
    row, j, k = wp.tid()
    rel = relation[j, k]
    if rel == NO_RELATION:
        return
    Sj = joint_S_s[row, j]
    Sk = joint_S_s[row, k]
    wj = wp.spatial_bottom(Sj)
    dg = float(0.0)
    if rel == ABOVE:
        h = wp.cross(wp.spatial_bottom(Sk), gravity)
        dg = subtree_mass[j] * wp.dot(wp.spatial_top(Sj), h) + wp.dot(wj, wp.cross(moment[row, j], h))
    else:
        dC = subtree_mass[k] * wp.spatial_top(Sk) + wp.cross(wp.spatial_bottom(Sk), moment[row, k])
        dg = -wp.dot(wj, wp.cross(dC, gravity))
    jacobian[row, start_idx + j, k] = weight * dg


@wp.kernel
def _fill_column(grad: wp.array2d(dtype=wp.float32), row_in_block: int, jacobian: wp.array3d(dtype=wp.float32)):
    row, k = wp.tid()
    jacobian[row, row_in_block, k] = grad[row, k]


def gravity_tables(model, who: str = "IKObjectiveGravityTorque") -> dict:
    """Host tables per dof (``kind``, ``axis``, ``parent`` body, ``X_p``, the CSR ``subtree_start`` /
    ``subtree_bodies`` of the bodies it moves, ``subtree_mass`` [kg]) and ``relation (D, D)``.

    Raises:
        NotImplementedError: For a D6 joint with dofs (naming it).
    """
    jt, parent_body = model.joint_type.numpy(), model.joint_parent.numpy()
    child, ancestor = model.joint_child.numpy(), model.joint_ancestor.numpy()
    qd_start, mass = model.joint_qd_start.numpy(), model.body_mass.numpy()
    J, D = model.joint_count, model.joint_dof_count
    children: dict[int, list[int]] = {}
    for j in range(J):
        children.setdefault(int(parent_body[j]), []).append(int(child[j]))

    def subtree(body):
        out, stack = [], [body]
        while stack:
            b = stack.pop()
            out.append(b)
            stack.extend(children.get(b, ()))
        return sorted(out)

    def above(j):
        out, a = set(), int(ancestor[j])
        while a >= 0:
            out.add(a)
            a = int(ancestor[a])
        return out

    joint_of = np.repeat(np.arange(J), np.diff(qd_start))
    ups = [above(j) for j in range(J)]
    kind = np.zeros(D, np.int32)
    starts, bodies = [0], []
    for d in range(D):
        j = joint_of[d]
        if jt[j] == JointType.D6:
            raise NotImplementedError(f"{who}: joint {model.joint_label[j]!r} is a D6 joint; "
                                      f"gravity torques are implemented for revolute and prismatic joints (free and ball joints carry none)")
        kind[d] = REVOLUTE if jt[j] == JointType.REVOLUTE else PRISMATIC if jt[j] == JointType.PRISMATIC else NONE
        bodies.extend(subtree(int(child[j])))
        starts.append(len(bodies))
    relation = np.zeros((D, D), np.int32)
    for d in np.flatnonzero(kind != NONE):
        for k in range(D):
            jd, jk = joint_of[d], joint_of[k]
            relation[d, k] = ABOVE if jk in ups[jd] else WITHIN if (jk == jd or jd in ups[jk]) else NO_RELATION
    starts = np.array(starts, np.int32)
    sub_mass = np.array([mass[bodies[starts[d] : starts[d + 1]]].sum() for d in range(D)], np.float32)
    X_p = model.joint_X_p.numpy()[joint_of] if D else np.zeros((0, 7), np.float32)
    return {"kind": kind, "axis": model.joint_axis.numpy().reshape(D, 3), "parent": parent_body[joint_of].astype(np.int32),
            "X_p": X_p, "subtree_start": starts, "subtree_bodies": np.array(bodies, np.int32), "subtree_mass": sub_mass,
            "relation": relation}


class IKObjectiveGravityTorque(IKObjective):
    """The joint torques that hold each frame's pose against gravity, squared: one residual row per dof,
    ``weight * g_j(q)`` [N m or N before the weight] on the dofs of revolute and prismatic joints (zero rows
    on free and ball joints), ``g`` Newton's inverse dynamics at zero velocity and acceleration (module
    docstring), gravity ``model.gravity`` of world 0 read at construction. A per-frame Newton objective with an
    analytic Jacobian (and Warp autodiff): it works with ``IKOptimizerLM`` and the trajectory optimizers.

    Args:
        model: The Newton model; weight: Scalar weight [1/(N m)] (default 1e-3).

    Raises:
        ValueError: A negative or non-finite ``weight``; NotImplementedError: a D6 joint.
    """

    name = "IKObjectiveGravityTorque"

    def __init__(self, model, weight: float = 1e-3):
        super().__init__()
        self.weight = check_weight(weight, self.name)
        self.model = model
        self.tables = gravity_tables(model, self.name)
        self.gravity = np.asarray(model.gravity.numpy(), np.float64).reshape(-1, 3)[0]
        self._arrays = None

    def residual_dim(self) -> int:
        return self.model.joint_dof_count

    def supports_analytic(self) -> bool:
        return True

    def init_buffers(self, model, jacobian_mode) -> None:
        """The tables on the device, the subtree moments' scratch ``(n_batch, D)`` and, for autodiff, one seed per row of the block."""
        self._require_batch_layout()
        if model is not self.model:
            raise ValueError(f"{self.name}: built for another model")
        dev, t = self.device, self.tables
        dtypes = {"axis": wp.vec3, "X_p": wp.transform, "subtree_mass": wp.float32}
        self._arrays = {k: wp.array(v, dtype=dtypes.get(k, wp.int32), device=dev) for k, v in t.items()}
        self._com = wp.array(model.body_com.numpy(), dtype=wp.vec3, device=dev)
        self._mass = wp.array(model.body_mass.numpy(), dtype=wp.float32, device=dev)
        self._moment = wp.zeros((self.n_batch, model.joint_dof_count), dtype=wp.vec3, device=dev)
        self._seeds = None
        if jacobian_mode == IKJacobianType.AUTODIFF:
            self._seeds = []
            for d in range(model.joint_dof_count):
                e = np.zeros((self.n_batch, self.total_residuals), np.float32)
                e[:, self.residual_offset + d] = 1.0
                self._seeds.append(wp.array(e.reshape(-1), dtype=wp.float32, device=dev))

    def compute_residuals(self, body_q, joint_q, model, residuals, start_idx, problem_idx) -> None:
        a = self._arrays
        wp.launch(gravity_residuals, dim=(body_q.shape[0], model.joint_dof_count),
                  inputs=[body_q, a["kind"], a["axis"], a["parent"], a["X_p"], a["subtree_start"], a["subtree_bodies"], self._com, self._mass,
                          a["subtree_mass"], wp.vec3(*self.gravity), self.weight, start_idx], outputs=[residuals], device=self.device)

    def compute_jacobian_analytic(self, body_q, joint_q, model, jacobian, joint_S_s, start_idx) -> None:
        a, n, D = self._arrays, body_q.shape[0], model.joint_dof_count
        wp.launch(subtree_moments, dim=(n, D), inputs=[body_q, a["subtree_start"], a["subtree_bodies"], self._com, self._mass],
                  outputs=[self._moment], device=self.device)
        wp.launch(gravity_jacobian, dim=(n, D, D), inputs=[joint_S_s, self._moment, a["relation"], a["subtree_mass"], wp.vec3(*self.gravity),
                                                          self.weight, start_idx], outputs=[jacobian], device=self.device)

    def compute_jacobian_autodiff(self, tape, model, jacobian, start_idx, dq_dof) -> None:
        for d, seed in enumerate(self._seeds):
            tape.backward(grads={tape.outputs[0]: seed})
            wp.launch(_fill_column, dim=(self.n_batch, model.joint_dof_count), inputs=[tape.gradients[dq_dof], start_idx + d],
                      outputs=[jacobian], device=self.device)
            tape.zero()


def gravity_torques(model, joint_q, device=None) -> np.ndarray:
    """``g(q)`` [N m or N] of every row of ``joint_q`` ``(n, joint_coord_count)`` on revolute and prismatic
    dofs (0 elsewhere), ``(n, joint_dof_count)`` float32: Newton's forward kinematics, then this module's
    kernel with weight 1. For reports and tests."""
    obj = IKObjectiveGravityTorque(model, weight=1.0)
    pose = forward_kinematics(model, np.asarray(joint_q, np.float32))
    dev = device or model.device
    body_q = wp.array(pose.astype(np.float32), dtype=wp.transform, device=dev)
    obj.set_batch_layout(model.joint_dof_count, 0, len(pose))
    obj.bind_device(dev)
    obj.init_buffers(model, IKJacobianType.ANALYTIC)
    out = wp.zeros((len(pose), model.joint_dof_count), dtype=wp.float32, device=dev)
    obj.compute_residuals(body_q, None, model, out, 0, None)
    return out.numpy()
