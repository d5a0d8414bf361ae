"""The trajectory objectives, now ``newton_branch.baselines.trajectory.objectives`` (this path re-exports them)."""

from newton_branch.baselines.trajectory.objectives import (  # noqa: F401
    DERIVATIVES,
    STENCILS,
    IKObjectiveJointReference,
    IKObjectiveSmoothness,
    scalar_dof_coordinates,
)
