"""The native trajectory solver: ``TrajectoryIKDense`` (``dense``), its kernels (``kernels``: temporal
residuals, superblock assembly, reductions, the block-Thomas kernel) and the objectives Newton 1.8 lacks
(``objectives``: ``IKObjectiveSmoothness``, ``IKObjectiveJointReference``)."""

from .dense import DEFAULT_ITERATIONS, TrajectoryIKDense, frame_layout  # noqa: F401
from .objectives import IKObjectiveJointReference, IKObjectiveSmoothness, scalar_dof_coordinates  # noqa: F401
