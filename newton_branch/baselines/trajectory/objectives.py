"""Trajectory objectives Newton 1.8 lacks: ``IKObjectiveSmoothness`` (joint velocity or acceleration by
finite differences between neighbouring frames) and ``IKObjectiveJointReference`` (a per-frame pull
towards reference coordinates).

Both act on the dofs of one-coordinate joints (revolute, prismatic, D6 axes: ``SCALAR_JOINTS``), whose
coordinate is the dof's integral, so a finite difference of coordinates is exactly linear in the step.
The dofs of free, ball and distance joints (a quaternion per joint) carry neither term.

Conventions: coordinates [m or rad]; ``dt`` [s]; residuals are Newton's (weighted, squared-summed).
"""

from __future__ import annotations

import numpy as np

import newton_branch as br
from newton_branch.newton_ik.model import SCALAR_JOINTS, dof_coordinates, host
from newton_branch.newton_ik.objectives import IKObjectivePosture

DERIVATIVES = (1, 2)
# Finite-difference stencils over frames t, t+1, t+2 (unscaled): velocity q_{t+1} - q_t, acceleration
# q_{t+2} - 2 q_{t+1} + q_t.
STENCILS = {1: (-1.0, 1.0), 2: (1.0, -2.0, 1.0)}


def scalar_dof_coordinates(model) -> np.ndarray:
    """Per Newton dof, the coordinate it integrates when its joint is a one-coordinate joint
    (``SCALAR_JOINTS``), else ``-1``; shape ``[joint_dof_count]``, int32."""
    full = br.Articulation.from_newton(model)
    coords = dof_coordinates(model)
    out = np.full(model.joint_dof_count, -1, np.int32)
    for b in range(full.n_bodies):
        s, w = full.dof_start[b], full.dof_width[b]
        if w and full.joint_types[b] in SCALAR_JOINTS:
            out[s : s + w] = coords[s : s + w]
    return out


class IKObjectiveSmoothness:
    """Finite-difference smoothness between neighbouring frames of a trajectory.

    For every problem, every frame ``t`` whose stencil lies inside the problem's frames, and every dof of a
    one-coordinate joint: ``weight * (q_{t+1} - q_t) / dt`` (``derivative=1``, joint velocity) or
    ``weight * (q_{t+2} - 2 q_{t+1} + q_t) / dt**2`` (``derivative=2``, acceleration). A trajectory optimizer
    (``TrajectoryIKDense``, ``TrajectoryIKBranch``) evaluates it: it couples frames, unlike Newton's objectives.

    Args:
        model: The Newton model; derivative: 1 (velocity) or 2 (acceleration).
        dt: Time between frames [s] (default 1/30, the paper's 30 Hz).
        weight: Scalar weight (default 0.05, the paper's Fig. 2b velocity weight).

    Raises:
        ValueError: A derivative other than 1 or 2, a non-positive or non-finite ``dt``, a negative or non-finite ``weight``.
    """

    def __init__(self, model, derivative: int = 1, dt: float = 1.0 / 30.0, weight: float = 0.05):
        if derivative not in DERIVATIVES:
            raise ValueError(f"IKObjectiveSmoothness: derivative {derivative!r}; choose 1 (velocity) or 2 (acceleration)")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"IKObjectiveSmoothness: dt must be a positive time step in seconds, got {dt!r}")
        if not (np.isfinite(weight) and weight >= 0):
            raise ValueError(f"IKObjectiveSmoothness: weight must be finite and >= 0, got {weight!r}")
        self.model, self.derivative, self.dt, self.weight = model, int(derivative), float(dt), float(weight)
        self.dof_coordinates = scalar_dof_coordinates(model)

    @property
    def width(self) -> int:
        """Frames one residual reads (``derivative + 1``)."""
        return self.derivative + 1

    def coefficients(self) -> np.ndarray:
        """The stencil scaled by ``weight / dt**derivative``: ``float32[width]``."""
        return (np.asarray(STENCILS[self.derivative]) * (self.weight / self.dt**self.derivative)).astype(np.float32)

    def residuals(self, joint_q, n_frames: int) -> np.ndarray:
        """The residuals on the host (float64), ``(n_problems, n_frames - derivative, joint_dof_count)``,
        of coordinates ``joint_q`` ``(n_problems * n_frames, joint_coord_count)``; zero on the dofs of
        multi-coordinate joints. For tests and reports."""
        q = np.asarray(host(joint_q), np.float64).reshape(-1, n_frames, self.model.joint_coord_count)
        c = np.asarray(STENCILS[self.derivative]) * (self.weight / self.dt**self.derivative)
        out = np.zeros((q.shape[0], n_frames - self.derivative, self.model.joint_dof_count))
        dofs = np.flatnonzero(self.dof_coordinates >= 0)
        qd = q[:, :, self.dof_coordinates[dofs]]
        for i, ci in enumerate(c):
            out[:, :, dofs] += ci * qd[:, i : n_frames - self.derivative + i]
        return out


class IKObjectiveJointReference(IKObjectivePosture):
    """Pull every frame towards reference coordinates: one residual row per dof,
    ``weight * (q_c(d) - reference_c(d))`` on the dofs of one-coordinate joints (zero rows elsewhere).
    A per-frame objective (``IKObjectivePosture`` with one weight on every such dof), so it works with
    ``IKOptimizerLM``, ``IKOptimizerBranch`` and the trajectory optimizers alike.

    Args:
        model: The Newton model.
        reference_q: Reference coordinates [m or rad], shape ``[joint_coord_count]``, shared by every
            row; change it with ``set_rest_pose``.
        weight: Scalar weight (default 1e-3).
    """

    def __init__(self, model, reference_q, weight: float = 1e-3):
        if not (np.isfinite(weight) and weight >= 0):
            raise ValueError(f"IKObjectiveJointReference: weight must be finite and >= 0, got {weight!r}")
        ref = np.array(host(reference_q), dtype=np.float32).reshape(-1)
        if ref.size != model.joint_coord_count:
            raise ValueError(f"IKObjectiveJointReference: reference_q has {ref.size} entries; the model has {model.joint_coord_count} coordinates")
        weights = np.where(scalar_dof_coordinates(model) >= 0, np.float32(weight), np.float32(0.0))
        super().__init__(ref, weights)
        self.weight = float(weight)
