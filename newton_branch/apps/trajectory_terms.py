"""The terms of the waypoint-tracking trajectory task (``apps.trajectories``): their default weights and the
checks that need no model, shared by the task, the ``traj`` command and trajectory scenes (``apps.scene_files``)."""

from __future__ import annotations

import math

import numpy as np

DEFAULT_WEIGHTS = {"position": 1.0, "rotation": 0.5, "limit": 10.0, "velocity": 0.05, "acceleration": 0.0005, "reference": 1e-3,
                   "jerk": 0.0, "velocity_limit": 0.0, "anchor": 1.0, "gravity_torque": 0.0}  # the last four: off unless weighted


def check_terms(frames: int, weights: dict, anchors=(), velocity_limits=None) -> None:
    """The task's weights (names of ``DEFAULT_WEIGHTS``, finite, >= 0), anchor frames (ints in 1 .. frames - 1,
    distinct: frame 0 is fixed) and velocity limits (positive), before any model exists.

    Raises:
        ValueError: Naming the weight, or the objective and field (``IKObjectiveFrameAnchor: frames: ...``).
    """
    unknown = set(weights) - set(DEFAULT_WEIGHTS)
    if unknown:
        raise ValueError(f"unknown weights {sorted(unknown)}; the task has {', '.join(DEFAULT_WEIGHTS)}")
    for k, v in weights.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v >= 0):
            raise ValueError(f"weight {k!r} must be finite and >= 0, got {v!r}")
    for f in anchors:
        if isinstance(f, bool) or not isinstance(f, (int, np.integer)) or not 0 <= f < frames:
            raise ValueError(f"IKObjectiveFrameAnchor: frames: frame {f!r} is out of range; the trajectory has frames 0 .. {frames - 1}")
        if f == 0:
            raise ValueError(f"IKObjectiveFrameAnchor: frames: frame 0 is fixed (the first waypoint); anchor frames 1 .. {frames - 1}")
    if len(set(anchors)) != len(anchors):
        raise ValueError(f"IKObjectiveFrameAnchor: frames {list(anchors)} repeats a frame")
    if velocity_limits is not None:
        limits = np.atleast_1d(np.asarray(velocity_limits, np.float64))
        if limits.ndim != 1 or not np.all(limits > 0):
            raise ValueError(f"IKObjectiveVelocityLimit: limits must be positive velocities [rad/s or m/s], got {velocity_limits!r}")
