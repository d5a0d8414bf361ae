"""The native trajectory solver's kernels, now ``newton_branch.baselines.trajectory.kernels`` (re-exported)."""

from newton_branch.baselines.trajectory.kernels import (  # noqa: F401
    FIXED,
    FREE,
    PADDED,
    accept_rows,
    frame_blocks,
    keep_held_rows,
    predicted_reduction,
    scatter_step,
    temporal_blocks,
    temporal_residuals,
    thomas_kernel,
    trajectory_costs,
    update_trajectories,
)
