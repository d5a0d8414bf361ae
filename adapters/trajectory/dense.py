"""``TrajectoryIKDense``, now ``newton_branch.baselines.trajectory.dense`` (this path re-exports it)."""

from newton_branch.baselines.trajectory.dense import (  # noqa: F401
    DEFAULT_ITERATIONS,
    REDUCE_BLOCK_DIM,
    THOMAS_BLOCK_DIM,
    TrajectoryIKDense,
    check_targets,
    frame_layout,
    split_objectives,
)
