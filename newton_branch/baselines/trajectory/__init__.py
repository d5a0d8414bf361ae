"""The native trajectory solver: ``TrajectoryIKDense`` (``dense``), its kernels (``kernels``: temporal
residuals, superblock assembly, reductions, the block-Thomas kernel) and the objectives Newton 1.8 lacks
(``objectives``: ``IKObjectiveSmoothness``, ``IKObjectiveVelocityLimit``, ``IKObjectiveFrameAnchor``,
``IKObjectiveJointReference``; ``gravity``: ``IKObjectiveGravityTorque``)."""

from .dense import DEFAULT_ITERATIONS, TrajectoryIKDense, frame_layout  # noqa: F401
from .gravity import IKObjectiveGravityTorque, gravity_torques  # noqa: F401
from .objectives import (  # noqa: F401
    IKObjectiveFrameAnchor,
    IKObjectiveJointReference,
    IKObjectiveSmoothness,
    IKObjectiveVelocityLimit,
    TemporalObjective,
    scalar_dof_coordinates,
    velocity_limits,
)
