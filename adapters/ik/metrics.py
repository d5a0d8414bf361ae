"""IK solutions measured through Newton: its forward kinematics (``newton_ik.model.forward_kinematics``), each problem's
best cost (``best_costs``) and ``ik_metrics``; the verdicts are ``newton_branch.verify.ik``."""

from __future__ import annotations

import numpy as np

import newton_branch as br
from newton_branch.newton_ik.model import NO_LIMIT_SPAN, dof_coordinates, forward_kinematics
from newton_branch.verify.ik import quality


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
