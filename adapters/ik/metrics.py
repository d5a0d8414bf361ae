"""IK solutions measured through Newton: its forward kinematics (``forward_kinematics``), each problem's
best cost (``best_costs``) and ``ik_metrics``; the verdicts are ``newton_branch.verify.ik``."""

from __future__ import annotations

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.newton_ik._newton import eval_fk_batched
from newton_branch.newton_ik.model import NO_LIMIT_SPAN, dof_coordinates
from newton_branch.verify.ik import quality


def forward_kinematics(model, joint_q) -> np.ndarray:
    """Newton's FK of ``joint_q`` ``(n, n_coords)``: body poses ``(n, n_bodies, 7)`` (numpy)."""
    q = wp.array(np.ascontiguousarray(joint_q, dtype=np.float32), dtype=wp.float32, device=model.device)
    n = q.shape[0]
    body_q = wp.zeros((n, model.body_count), dtype=wp.transform, device=model.device)
    body_qd = wp.zeros((n, model.body_count), dtype=wp.spatial_vector, device=model.device)
    qd = wp.zeros((n, model.joint_dof_count), dtype=wp.float32, device=model.device)
    eval_fk_batched(model, q, qd, body_q, body_qd)
    return body_q.numpy().copy()


def best_costs(solver) -> np.ndarray:
    """Each problem's cost after ``solver.step`` (any ``newton.ik.IKSolver``, or one with its
    attributes): the cost of the seed ``IKSolver.step`` selected, read from ``solver.costs`` (per seed,
    ``[n_problems * n_seeds]``, seeds of a problem adjacent) at ``solver.best_indices`` (one seed:
    seed 0). Returns ``(n_problems,)`` float64 (numpy; synchronizes)."""
    n, k = int(solver.n_problems), int(solver.n_seeds)
    costs = np.asarray(solver.costs.numpy(), np.float64).reshape(n, k)
    best = np.zeros(n, np.int64) if k == 1 else np.asarray(solver.best_indices.numpy(), np.int64)
    return costs[np.arange(n), best].copy()


def ik_metrics(model, joint_q, links, positions, rotations=None, *, offsets=None, rotation_offsets=None) -> dict:
    """``verify.ik.quality`` of the solutions ``joint_q`` ``(n, n_coords)`` of ``model`` at the end-effector
    ``links`` (names or body indices), with Newton's forward kinematics and the model's joint limits."""
    full = br.Articulation.from_newton(model)
    bodies = [full.body_index(link) for link in ([links] if isinstance(links, (str, int)) else links)]
    joint_q = np.asarray(joint_q, np.float32)
    pose = forward_kinematics(model, joint_q)[:, bodies]
    lo, hi = model.joint_limit_lower.numpy().astype(np.float64), model.joint_limit_upper.numpy().astype(np.float64)
    coord = dof_coordinates(model)
    limited = np.flatnonzero((hi - lo <= NO_LIMIT_SPAN) & (coord >= 0))
    return quality(pose, joint_q, positions, rotations, offsets=offsets, rotation_offsets=rotation_offsets,
                   limits=(coord[limited], lo[limited], hi[limited]))
