"""The native trajectory solver's kernels, now ``newton_branch.baselines.trajectory.kernels`` (re-exported)."""

from newton_branch.baselines.trajectory.kernels import (  # noqa: F401
    FIXED,
    FREE,
    PADDED,
    accept_rows,
    anchor_residuals,
    frame_blocks,
    keep_held_rows,
    predicted_reduction,
    scatter_step,
    stencil_residuals,
    temporal_blocks,
    thomas_kernel,
    trajectory_costs,
    update_trajectories,
    velocity_hinge_residuals,
)
