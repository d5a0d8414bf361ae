"""Trajectory objectives Newton 1.8 lacks (names as newton#3547's ``IKSolverTrajectory``).

Temporal (``TemporalObjective``, evaluated by ``TrajectoryIKDense`` and ``TrajectoryIKBranch``): one residual
per problem, stencil start ``t`` and dof. ``IKObjectiveSmoothness`` (joint velocity, acceleration or jerk by
finite differences), ``IKObjectiveVelocityLimit`` (a hinge on the finite-difference joint velocity above each
dof's limit), ``IKObjectiveFrameAnchor`` (listed frames pulled to given coordinates: a soft waypoint).
Per-frame (Newton ``IKObjective`` rows): ``IKObjectiveJointReference``; ``IKObjectiveGravityTorque`` (``gravity``).

All act on the dofs of one-coordinate joints (revolute, prismatic, D6 axes: ``SCALAR_JOINTS``), whose
coordinate is the dof's integral; free, ball and distance joints (a quaternion per joint) carry none.
Conventions: coordinates [m or rad]; ``dt`` [s]; residuals are Newton's (weighted, squared-summed).
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.newton_ik.model import SCALAR_JOINTS, dof_coordinates, host
from newton_branch.newton_ik.objectives import IKObjectivePosture

from . import kernels

DERIVATIVES = (1, 2, 3)
DERIVATIVE_NAMES = {1: "velocity", 2: "acceleration", 3: "jerk"}
# Finite-difference stencils over frames t .. t + derivative (unscaled): velocity q_{t+1} - q_t,
# acceleration q_{t+2} - 2 q_{t+1} + q_t, jerk q_{t+3} - 3 q_{t+2} + 3 q_{t+1} - q_t.
STENCILS = {1: (-1.0, 1.0), 2: (1.0, -2.0, 1.0), 3: (-1.0, 3.0, -3.0, 1.0)}
MAX_WIDTH = max(len(s) for s in STENCILS.values())  # frames one temporal residual reads at most
NO_VELOCITY_LIMIT = 9.9e5  # Newton's default joint_velocity_limit is 1e6: a dof at or above this has none set


def scalar_dof_coordinates(model) -> np.ndarray:
    """Per Newton dof, the coordinate it integrates when its joint is a one-coordinate joint
    (``SCALAR_JOINTS``), else ``-1``; shape ``[joint_dof_count]``, int32."""
    full = br.Articulation.from_newton(model)
    coords = dof_coordinates(model)
    out = np.full(model.joint_dof_count, -1, np.int32)
    for b in range(full.n_bodies):
        s, w = full.dof_start[b], full.dof_width[b]
        if w and full.joint_types[b] in SCALAR_JOINTS:
            out[s : s + w] = coords[s : s + w]
    return out


def check_dt(dt, who: str) -> float:
    """``dt`` as a float, or ``ValueError`` naming ``who`` and the field."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)) or not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"{who}: dt must be a positive time step in seconds, got {dt!r}")
    return float(dt)


def check_weight(weight, who: str) -> float:
    """``weight`` as a float, or ``ValueError`` naming ``who`` and the field (finite and >= 0)."""
    if isinstance(weight, bool) or not isinstance(weight, (int, float, np.floating, np.integer)) or not (np.isfinite(weight) and weight >= 0):
        raise ValueError(f"{who}: weight must be finite and >= 0, got {weight!r}")
    return float(weight)


class TemporalObjective:
    """Base of the objectives a trajectory optimizer evaluates over frames: for every problem ``p``,
    stencil start ``t`` (the stencil's ``width`` frames inside the problem's frames) and dof ``d`` of a
    one-coordinate joint, a residual ``r = f(x)`` of ``x = sum_i c_i q_{t+i}`` (``c = coefficients()``);
    its Jacobian on ``q_{t+i}`` is ``slope * c_i`` with ``slope = f'(x)``, written beside ``r`` by
    ``launch``. ``span = width - 1`` frames are coupled, so superblocks need ``kb >= span``.

    Attributes:
        model, dof_coordinates (``int32[joint_dof_count]``, ``scalar_dof_coordinates``), width, span.
    """

    name = "TemporalObjective"
    width = 1

    def __init__(self, model):
        self.model = model
        self.dof_coordinates = scalar_dof_coordinates(model)

    @property
    def span(self) -> int:
        """Frames a residual reaches past its first (``width - 1``)."""
        return self.width - 1

    def coefficients(self) -> np.ndarray:
        """``c``: ``float32[width]``."""
        raise NotImplementedError

    def bind(self, n_frames: int, n_problems: int, fixed_frames, device, who: str) -> dict:
        """Check the objective against a solver's frames and return the device arrays its ``launch`` reads
        (the solver keeps them: one objective may serve several solvers). Called at construction.

        Raises:
            ValueError: Naming the objective and the field.
        """
        return {"coords": wp.array(self.dof_coordinates, dtype=wp.int32, device=device)}

    def launch(self, data: dict, joint_q, frame_counts, n_frames: int, k: int, out, slope, device) -> None:
        """Write ``r`` and ``slope`` into slot ``k`` of ``out`` and ``slope`` ``(P, K, T, D)`` (zero where
        the stencil does not fit or the dof has no coordinate) from ``joint_q`` ``(P*T, C)``; ``data``: ``bind``'s."""
        raise NotImplementedError

    def _scalar_q(self, joint_q, n_frames: int):
        """``(q, dofs)``: the scalar dofs ``dofs`` and their coordinates ``q (P, n_frames, len(dofs))`` in float64."""
        q = np.asarray(host(joint_q), np.float64).reshape(-1, n_frames, self.model.joint_coord_count)
        dofs = np.flatnonzero(self.dof_coordinates >= 0)
        return q[:, :, self.dof_coordinates[dofs]], dofs


class IKObjectiveSmoothness(TemporalObjective):
    """Finite-difference smoothness between neighbouring frames of a trajectory.

    For every problem, stencil start ``t`` and dof of a one-coordinate joint: ``weight / dt**n`` times the
    ``n``-th forward difference, ``n = derivative``: ``(q_{t+1} - q_t)`` (1, velocity [rad/s]), ``(q_{t+2} -
    2 q_{t+1} + q_t)`` (2, acceleration [rad/s^2]) or ``(q_{t+3} - 3 q_{t+2} + 3 q_{t+1} - q_t)`` (3, jerk [rad/s^3]).

    Args:
        model: The Newton model; derivative: 1, 2 or 3.
        dt: Time between frames [s] (default 1/30, the paper's 30 Hz).
        weight: Scalar weight (default 0.05, the paper's Fig. 2b velocity weight).

    Raises:
        ValueError: A derivative outside 1..3, a non-positive or non-finite ``dt``, a negative or non-finite ``weight``.
    """

    name = "IKObjectiveSmoothness"

    def __init__(self, model, derivative: int = 1, dt: float = 1.0 / 30.0, weight: float = 0.05):
        if isinstance(derivative, bool) or derivative not in DERIVATIVES:
            raise ValueError(f"IKObjectiveSmoothness: derivative {derivative!r}; choose 1 (velocity), 2 (acceleration) or 3 (jerk)")
        self.dt, self.weight = check_dt(dt, self.name), check_weight(weight, self.name)
        super().__init__(model)
        self.derivative = int(derivative)
        self._exact = np.asarray(STENCILS[self.derivative]) * (self.weight / self.dt**self.derivative)

    @property
    def width(self) -> int:
        """Frames one residual reads (``derivative + 1``)."""
        return self.derivative + 1

    def coefficients(self) -> np.ndarray:
        """The stencil scaled by ``weight / dt**derivative``: ``float32[width]``."""
        return self._exact.astype(np.float32)

    def bind(self, n_frames, n_problems, fixed_frames, device, who) -> dict:
        return {**super().bind(n_frames, n_problems, fixed_frames, device, who),
                "coef": wp.array(self.coefficients(), dtype=wp.float32, device=device)}

    def launch(self, data, joint_q, frame_counts, n_frames, k, out, slope, device) -> None:
        wp.launch(kernels.stencil_residuals, dim=(out.shape[0], n_frames, out.shape[3]),
                  inputs=[joint_q, frame_counts, data["coords"], data["coef"], self.width, n_frames, k], outputs=[out, slope], device=device)

    def residuals(self, joint_q, n_frames: int) -> np.ndarray:
        """The residuals on the host (float64), ``(n_problems, n_frames - derivative, joint_dof_count)``,
        of coordinates ``joint_q`` ``(n_problems * n_frames, joint_coord_count)``; zero on the dofs of
        multi-coordinate joints. For tests and reports."""
        q, dofs = self._scalar_q(joint_q, n_frames)
        n = n_frames - self.derivative
        out = np.zeros((q.shape[0], n, self.model.joint_dof_count))
        out[:, :, dofs] = sum(c * q[:, i : n + i] for i, c in enumerate(self._exact))
        return out


def velocity_limits(model, limits, who: str = "IKObjectiveVelocityLimit") -> np.ndarray:
    """Per dof the velocity limit [rad/s or m/s], ``inf`` where there is none: ``limits`` ``None`` (the
    model's ``joint_velocity_limit`` where set, i.e. below ``NO_VELOCITY_LIMIT``), one number (every
    one-coordinate dof) or ``[joint_dof_count]`` (``inf``: no limit); ``inf`` on multi-coordinate dofs.

    Raises:
        ValueError: Naming ``who`` and ``limits``: a wrong size, a limit that is not positive (or NaN),
            or no dof with a limit.
    """
    coords = scalar_dof_coordinates(model)
    D = model.joint_dof_count
    if limits is None:
        given = np.asarray(model.joint_velocity_limit.numpy(), np.float64)
        given = np.where(given >= NO_VELOCITY_LIMIT, np.inf, given)
    else:
        given = np.asarray(host(limits), np.float64).reshape(-1)
        if given.size == 1:
            given = np.full(D, given[0])
        if given.size != D:
            raise ValueError(f"{who}: limits has {given.size} entries; give one number or one per dof ({D}, joint_dof_count)")
    bad = [d for d in range(D) if coords[d] >= 0 and not given[d] > 0]
    if bad:
        raise ValueError(f"{who}: limits must be positive velocities [rad/s or m/s] (inf: no limit); dof {bad[0]} has {float(given[bad[0]])!r}")
    out = np.where(coords >= 0, given, np.inf)
    if not np.isfinite(out).any():
        raise ValueError(f"{who}: limits: no dof of a one-coordinate joint has a velocity limit"
                         f"{' (the model sets none)' if limits is None else ''}; pass limits")
    return out


class IKObjectiveVelocityLimit(TemporalObjective):
    """A hinge on the finite-difference joint velocity above each dof's limit: for every problem, frame
    pair ``(t, t+1)`` and dof ``d`` of a one-coordinate joint with a limit, ``weight * max(0, |v| - L_d)``
    with ``v = (q_{t+1} - q_t) / dt`` [rad/s or m/s]. Exactly zero (residual and Jacobian) within the limit;
    above it, the Jacobian is ``weight * sign(v) / dt`` on ``q_{t+1}`` and its negative on ``q_t``.

    Args:
        model: The Newton model.
        limits: ``L`` [rad/s or m/s]: ``None`` (default: the model's ``joint_velocity_limit`` where set, i.e.
            below Newton's default 1e6), one number for every dof, or ``[joint_dof_count]`` (``inf``: none).
        dt: Time between frames [s] (default 1/30); weight: Scalar weight (default 10, as the joint limits).

    Raises:
        ValueError: A limit that is not positive, no limited dof, a bad ``dt`` or ``weight`` (naming the field).
    """

    name = "IKObjectiveVelocityLimit"
    width = 2

    def __init__(self, model, limits=None, dt: float = 1.0 / 30.0, weight: float = 10.0):
        self.dt, self.weight = check_dt(dt, self.name), check_weight(weight, self.name)
        super().__init__(model)
        self.limits = velocity_limits(model, limits, self.name)

    def coefficients(self) -> np.ndarray:
        """``(-1, 1) / dt``: ``x`` is the joint velocity."""
        return np.array([-1.0, 1.0], np.float32) / np.float32(self.dt)

    def bind(self, n_frames, n_problems, fixed_frames, device, who) -> dict:
        return {**super().bind(n_frames, n_problems, fixed_frames, device, who),
                "limits": wp.array(self.limits.astype(np.float32), dtype=wp.float32, device=device)}

    def launch(self, data, joint_q, frame_counts, n_frames, k, out, slope, device) -> None:
        wp.launch(kernels.velocity_hinge_residuals, dim=(out.shape[0], n_frames, out.shape[3]),
                  inputs=[joint_q, frame_counts, data["coords"], data["limits"], float(self.coefficients()[1]), self.weight, n_frames, k],
                  outputs=[out, slope], device=device)

    def velocities(self, joint_q, n_frames: int) -> np.ndarray:
        """``v`` on the host (float64), ``(n_problems, n_frames - 1, joint_dof_count)`` (zero on dofs without a coordinate)."""
        q, dofs = self._scalar_q(joint_q, n_frames)
        out = np.zeros((q.shape[0], n_frames - 1, self.model.joint_dof_count))
        out[:, :, dofs] = np.diff(q, axis=1) / self.dt
        return out

    def residuals(self, joint_q, n_frames: int) -> np.ndarray:
        """The hinge residuals on the host (float64), ``(n_problems, n_frames - 1, joint_dof_count)``."""
        return self.weight * np.maximum(0.0, np.abs(self.velocities(joint_q, n_frames)) - self.limits)


class IKObjectiveFrameAnchor(TemporalObjective):
    """Pull the listed frames of every problem to given coordinates, a soft waypoint (``fixed_frames``
    pins a frame instead): ``weight * (q_c(d) - anchor_c(d))`` for every listed frame and dof of a
    one-coordinate joint [rad or m before the weight]. Frames past a problem's ``frame_counts`` are padding
    and carry none. The per-frame objectives (poses, limits) keep acting on anchored frames.

    Args:
        model: The Newton model; frames: distinct frame indices >= 0 (the optimizer checks them against its frames).
        q_anchor: Coordinates [m or rad]: ``[joint_coord_count]`` (every listed frame), ``[F, joint_coord_count]``
            (one per listed frame, ``F = len(frames)``) or ``[n_problems, F, joint_coord_count]``.
        weight: Scalar weight (default 1).

    Raises:
        ValueError: Naming the field: no frame, a frame that is not an int >= 0 or repeats, a ``q_anchor``
            of another shape or not finite, a bad ``weight``; at the optimizer a frame out of range or fixed.
    """

    name = "IKObjectiveFrameAnchor"

    def __init__(self, model, frames, q_anchor, weight: float = 1.0):
        self.weight = check_weight(weight, self.name)
        super().__init__(model)
        frames = [frames] if isinstance(frames, (int, np.integer)) else list(frames)
        if not frames:
            raise ValueError(f"{self.name}: frames is empty; list the frames to anchor")
        for f in frames:
            if isinstance(f, bool) or not isinstance(f, (int, np.integer)) or f < 0:
                raise ValueError(f"{self.name}: frames: {f!r} is not a frame index (an int >= 0)")
        if len(set(frames)) != len(frames):
            raise ValueError(f"{self.name}: frames {frames} repeats a frame")
        self.frames = tuple(int(f) for f in frames)
        C, F = model.joint_coord_count, len(self.frames)
        a = np.asarray(host(q_anchor), np.float64)
        if a.shape == (C,):
            a = np.broadcast_to(a, (1, F, C))
        elif a.shape == (F, C):
            a = a[None]
        elif not (a.ndim == 3 and a.shape[1:] == (F, C)):
            raise ValueError(f"{self.name}: q_anchor has shape {a.shape}; give ({C},), ({F}, {C}) or (n_problems, {F}, {C}) "
                             f"(joint_coord_count {C}, {F} listed frames)")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{self.name}: q_anchor is not finite")
        self.q_anchor = np.array(a)

    def coefficients(self) -> np.ndarray:
        return np.ones(1, np.float32)

    def bind(self, n_frames, n_problems, fixed_frames, device, who) -> dict:
        fixed = {int(f) for f in ([fixed_frames] if isinstance(fixed_frames, (int, np.integer)) else (fixed_frames or ()))}
        for f in self.frames:
            if f >= n_frames:
                raise ValueError(f"{who}: {self.name}: frames: frame {f} is out of range; the trajectory has frames 0 .. {n_frames - 1}")
            if f in fixed:
                raise ValueError(f"{who}: {self.name}: frames: frame {f} is fixed (fixed_frames pins it); anchor free frames only")
        if self.q_anchor.shape[0] not in (1, n_problems):
            raise ValueError(f"{who}: {self.name}: q_anchor holds {self.q_anchor.shape[0]} problems; the solver has {n_problems}")
        coords = self.dof_coordinates
        values = np.zeros((n_problems, len(self.frames), len(coords)), np.float32)
        dofs = np.flatnonzero(coords >= 0)
        values[:, :, dofs] = np.broadcast_to(self.q_anchor, (n_problems, *self.q_anchor.shape[1:]))[:, :, coords[dofs]]
        slots = np.full(n_frames, -1, np.int32)
        slots[list(self.frames)] = np.arange(len(self.frames), dtype=np.int32)
        return {**super().bind(n_frames, n_problems, fixed_frames, device, who), "values": wp.array(values, dtype=wp.float32, device=device),
                "slots": wp.array(slots, dtype=wp.int32, device=device)}

    def launch(self, data, joint_q, frame_counts, n_frames, k, out, slope, device) -> None:
        wp.launch(kernels.anchor_residuals, dim=(out.shape[0], n_frames, out.shape[3]),
                  inputs=[joint_q, frame_counts, data["coords"], data["slots"], data["values"], self.weight, n_frames, k],
                  outputs=[out, slope], device=device)

    def residuals(self, joint_q, n_frames: int) -> np.ndarray:
        """The residuals on the host (float64), ``(n_problems, n_frames, joint_dof_count)``: nonzero on the
        listed frames only (padding not masked: for tests and reports)."""
        q, dofs = self._scalar_q(joint_q, n_frames)
        out = np.zeros((q.shape[0], n_frames, self.model.joint_dof_count))
        a = np.broadcast_to(self.q_anchor, (q.shape[0], *self.q_anchor.shape[1:]))[:, :, self.dof_coordinates[dofs]]
        for i, f in enumerate(self.frames):
            out[:, f, dofs] = self.weight * (q[:, f] - a[:, i])
        return out


class IKObjectiveJointReference(IKObjectivePosture):
    """Pull every frame towards reference coordinates: one residual row per dof,
    ``weight * (q_c(d) - reference_c(d))`` on the dofs of one-coordinate joints (zero rows elsewhere).
    A per-frame objective (``IKObjectivePosture`` with one weight on every such dof), so it works with
    ``IKOptimizerLM``, ``IKOptimizerBranch`` and the trajectory optimizers alike.

    Args:
        model: The Newton model.
        reference_q: Reference coordinates [m or rad], shape ``[joint_coord_count]``, shared by every
            row; change it with ``set_rest_pose``.
        weight: Scalar weight (default 1e-3).
    """

    def __init__(self, model, reference_q, weight: float = 1e-3):
        weight = check_weight(weight, "IKObjectiveJointReference")
        ref = np.array(host(reference_q), dtype=np.float32).reshape(-1)
        if ref.size != model.joint_coord_count:
            raise ValueError(f"IKObjectiveJointReference: reference_q has {ref.size} entries; the model has {model.joint_coord_count} coordinates")
        weights = np.where(scalar_dof_coordinates(model) >= 0, np.float32(weight), np.float32(0.0))
        super().__init__(ref, weights)
        self.weight = float(weight)
