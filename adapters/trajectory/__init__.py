"""Trajectory IK (paper Sec. IV-b): ``TrajectoryIKBranch``, the factor-and-substitute of
``TrajectoryIKDense`` generated on the frames plan, and its configurations (``branch``: ``candidates``,
``parse_configuration``, ``choose_configuration``).

``TrajectoryIKDense`` (the native reference, the registry's ``trajectory:native``), its kernels and the
objectives Newton 1.8 lacks (``IKObjectiveSmoothness``, ``IKObjectiveVelocityLimit``, ``IKObjectiveFrameAnchor``,
``IKObjectiveGravityTorque``, ``IKObjectiveJointReference``) are ``newton_branch.baselines.trajectory``, exported
here; the linear-solve gate is ``newton_branch.verify.trajectory``, here as ``gate``.
"""

from newton_branch.baselines.trajectory import (  # noqa: F401
    DEFAULT_ITERATIONS,
    IKObjectiveFrameAnchor,
    IKObjectiveGravityTorque,
    IKObjectiveJointReference,
    IKObjectiveSmoothness,
    IKObjectiveVelocityLimit,
    TemporalObjective,
    TrajectoryIKDense,
    frame_layout,
    gravity_torques,
    scalar_dof_coordinates,
    velocity_limits,
)
from newton_branch.verify import trajectory as gate  # noqa: F401

from .branch import (  # noqa: F401
    TIMES,
    TrajectoryIKBranch,
    auto_configuration,
    candidates,
    choose_configuration,
    configuration_name,
    parse_configuration,
)
