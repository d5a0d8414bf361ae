"""Autodiff of br.position / br.rotation_error through the twist relation reproduces newton.ik's
hand-written analytic rows: for Newton's own FK poses and motion subspaces, the dense system of our
linearized slots equals ``J^T J + lambda I`` and ``J^T r`` of IKOptimizerLM's analytic Jacobian."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, loaded, newton_kinematics

import newton_branch as br
from newton_branch import oracle
from newton_branch.apps.problems import orient, reach


@pytest.mark.parametrize("name,links", [("ur10", ["wrist_3_link"]), ("g1", ["left_wrist_yaw_link", "right_ankle_roll_link"])])
def test_rows_match_newton_analytic_objectives(name, links, rng):
    import newton.ik as ik

    shipped = loaded(name)
    model, robot = shipped.model, shipped.articulation
    B = 3
    ees = [robot.body_index(link) for link in links]
    offset = wp.vec3(0.05, -0.02, 0.1)
    tgt_p = rng.standard_normal((len(ees), B, 3)).astype(np.float32)
    tq = rng.standard_normal((len(ees), B, 4)).astype(np.float32)
    tq /= np.linalg.norm(tq, axis=-1, keepdims=True)
    objectives = []
    for k, b in enumerate(ees):
        objectives.append(ik.IKObjectivePosition(b, offset, wp.array(tgt_p[k], dtype=wp.vec3, device=DEVICE)))
        objectives.append(ik.IKObjectiveRotation(b, wp.quat_identity(), wp.array(tq[k], dtype=wp.vec4, device=DEVICE)))
    q0 = np.tile(model.joint_q.numpy(), (B, 1))
    q0 += 0.3 * rng.standard_normal(q0.shape).astype(np.float32)
    if robot.free_roots:  # keep the free root's quaternion normalized
        quat = q0[:, 3:7]
        q0[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    body_q, motion_subspace, J, r = newton_kinematics(model, q0.astype(np.float32), objectives)
    J_newton = J.numpy().astype(np.float64)
    r_newton = r.numpy().astype(np.float64)

    u = br.tangents(robot, instances=B, q=wp.zeros((B, robot.n_dofs), dtype=wp.float32, device=DEVICE))
    x = br.twists(u, pose=body_q, S=motion_subspace)
    prob = br.Problem()
    for k, b in enumerate(ees):  # one term per end-effector, in Newton's residual order
        prob.add(reach, b=x[b], target=tgt_p[k].reshape(B, 1, 3), offset=tuple(offset))
        prob.add(orient, b=x[b], target=tq[k].reshape(B, 1, 4), offset=(0.0, 0.0, 0.0, 1.0))
    lam = 0.25
    prob.add(br.damping(u, weight=lam))
    plan = br.plan(prob, br.order.tree(u))
    solver = br.compile(plan, br.Schedule.serial(plan), device=DEVICE)
    solver.linearize()
    for i in range(B):
        dense = oracle.of_solver(solver, i)
        J = J_newton[i]
        np.testing.assert_allclose(dense.H, J.T @ J + lam * np.eye(robot.n_dofs), rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(dense.g, J.T @ r_newton[i], rtol=1e-4, atol=1e-4)
