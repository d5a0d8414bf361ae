"""Trajectory IK (paper Sec. IV-b): ``TrajectoryIKBranch`` (``branch``), the factor-and-substitute of
``TrajectoryIKDense`` generated on the frames plan; its configurations (``candidates``, ``search_space``,
``parse_configuration``, ``configuration_name``, ``choose_configuration``, ``auto_configuration``) are the
trajectory policy's, ``newton_branch.tuning.trajectory``, exported here.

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
from newton_branch.plan.order import TIMES  # noqa: F401
from newton_branch.tuning.trajectory import (  # noqa: F401
    auto_configuration,
    candidates,
    choose_configuration,
    configuration_name,
    parse_configuration,
    search_space,
)
from newton_branch.verify import trajectory as gate  # noqa: F401

from .branch import TrajectoryIKBranch  # noqa: F401
