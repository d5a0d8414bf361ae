"""An inertia problem (a quadratic on the body twists) solved by the generated kernels, against
MuJoCo's float64 joint-space mass matrix (mj_fullM) of the same robot at the same configuration: the
assembled ``H`` and the response blocks ``(A H^-1 A^T)_bb`` (``Solver.response_blocks``) with MuJoCo's ``H``."""

from __future__ import annotations

import numpy as np
import warp as wp
from conftest import DEVICE, loaded, newton_kinematics
from test_solver import run_poisoned

import newton_branch as br
from newton_branch import oracle
from newton_branch.apps.robots import robot_xml


def spatial_inertia(mass, com_world, inertia_world):
    """6x6 inertia in Newton's twist coordinates (v at the world origin, w): 1/2 x^T M x is the energy."""
    cx = np.array([[0, -com_world[2], com_world[1]], [com_world[2], 0, -com_world[0]], [-com_world[1], com_world[0], 0]])
    A = np.hstack([np.eye(3), -cx])  # velocity of the centre of mass
    M = mass * A.T @ A
    M[3:, 3:] += inertia_world
    return M


def test_inertia_problem_matches_mujoco_mass_matrix(rng):
    import mujoco
    import newton.ik as ik

    shipped = loaded("ur10")
    model, robot = shipped.model, shipped.articulation
    B = 2
    q = rng.uniform(-2.0, 2.0, (B, robot.n_dofs)).astype(np.float32)
    # Newton's FK poses and world-frame motion subspaces at q (the inputs an adapter passes)
    dummy = [ik.IKObjectivePosition(robot.n_bodies - 1, wp.vec3(0.0), wp.zeros(B, dtype=wp.vec3, device=DEVICE))]
    pose, motion_subspace, _, _ = newton_kinematics(model, q, dummy)
    body_q = pose.numpy()
    mass, com, inertia = model.body_mass.numpy(), model.body_com.numpy(), model.body_inertia.numpy()
    inertias = np.zeros((B, robot.n_bodies, 6, 6), np.float32)
    for i in range(B):
        for b in range(robot.n_bodies):
            x, y, z, w = body_q[i, b, 3:]
            R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                          [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                          [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
            inertias[i, b] = spatial_inertia(mass[b], R @ com[b] + body_q[i, b, :3], R @ inertia[b] @ R.T)
    u = br.tangents(robot, instances=B, q=wp.array(q, dtype=wp.float32, device=DEVICE))
    x = br.twists(u, pose=pose, S=motion_subspace)
    prob = br.Problem()
    prob.add(br.quadratic(x, wp.array(inertias, dtype=wp.spatial_matrix, device=DEVICE)))
    prob.add(br.damping(u, weight=1e-9))  # keeps a term on every joint; negligible against M

    mj = mujoco.MjModel.from_xml_string(robot_xml(shipped.path)[0])  # the shipped robots carry no meshes
    data = mujoco.MjData(mj)
    names = [robot.joint_names[b].rsplit("/", 1)[-1] for b in range(robot.n_bodies)]
    for order in (br.order.tree(u), br.order.dense(u)):
        plan = br.plan(prob, order)
        solver = br.compile(plan, br.Schedule.levels(plan), device=DEVICE, columns=6)
        run_poisoned(solver, u)
        response = solver.response_blocks(x).numpy()  # (A H^-1 A^T)_bb from the same factorization
        for i in range(B):
            d = oracle.of_solver(solver, i)
            for j, name in enumerate(names):
                data.qpos[mj.joint(name).qposadr[0]] = q[i, robot.dof_start[j]]
            mujoco.mj_forward(mj, data)
            M = np.zeros((mj.nv, mj.nv))
            mujoco.mj_fullM(mj, data, M)
            perm = [mj.joint(name).dofadr[0] for name in names]
            H_mj = M[np.ix_(perm, perm)] + 1e-9 * np.eye(robot.n_dofs)
            np.testing.assert_allclose(d.H, H_mj, rtol=2e-4, atol=2e-4)
            for b in range(robot.n_bodies):  # the response blocks with MuJoCo's mass matrix
                A = d.twist_jacobian[plan.symbolic.block_id(x, b, 0)]
                want = A @ np.linalg.solve(H_mj, A.T)
                np.testing.assert_allclose(response[i, b], want, rtol=2e-3, atol=2e-3 * np.abs(want).max(), err_msg=f"body {b}")
