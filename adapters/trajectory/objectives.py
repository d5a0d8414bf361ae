"""The trajectory objectives, now ``newton_branch.baselines.trajectory.objectives`` and ``.gravity`` (this path re-exports them)."""

from newton_branch.baselines.trajectory.gravity import IKObjectiveGravityTorque, gravity_torques  # noqa: F401
from newton_branch.baselines.trajectory.objectives import (  # noqa: F401
    DERIVATIVES,
    STENCILS,
    IKObjectiveFrameAnchor,
    IKObjectiveJointReference,
    IKObjectiveSmoothness,
    IKObjectiveVelocityLimit,
    TemporalObjective,
    scalar_dof_coordinates,
    velocity_limits,
)
