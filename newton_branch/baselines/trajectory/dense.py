"""``TrajectoryIKDense``: Levenberg-Marquardt over whole trajectories, the native reference (paper
Sec. IV-b), written in Newton's style.

``n_problems`` trajectories of ``n_frames`` frames are ``n_problems * n_frames`` rows of
``newton.ik.IKOptimizerLM`` (row ``p * n_frames + t``): Newton's per-frame objectives, kinematics, analytic
Jacobians and step integration run unchanged on them; the temporal terms (``objectives.TemporalObjective``:
smoothness, velocity limits, frame anchors), the damping ``lambda``, the cost and the ratio test are per
trajectory. Every iteration assembles the block-tridiagonal normal equations in superblocks of ``kb`` frames
(the widest temporal stencil's span: 1 with velocity terms only, 2 with acceleration, 3 with jerk; fixed,
ragged and padded frames are identity rows) and solves them (``_solve_banded``: a block-Thomas Cholesky on
Warp tiles, one block of threads per trajectory).

Nothing allocates or synchronizes after construction: a whole solve captures with ``wp.ScopedCapture``.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import warp as wp

from newton_branch.newton_ik._newton import (
    IKJacobianType,
    IKObjective,
    IKObjectivePosition,
    IKObjectiveRotation,
    IKOptimizerLM,
    accept_reject,
    row_costs,
    specialized_instance,
)
from newton_branch.newton_ik.model import host
from newton_branch.newton_ik.objectives import validate_objectives

from . import kernels
from .gravity import IKObjectiveGravityTorque
from .objectives import MAX_WIDTH, IKObjectiveSmoothness, TemporalObjective, scalar_dof_coordinates

DEFAULT_ITERATIONS = 32  # the paper's trajectory protocol
THOMAS_BLOCK_DIM = 64
REDUCE_BLOCK_DIM = 64


def split_objectives(objectives, who: str) -> tuple[list, list]:
    """``(per_frame, temporal)``: Newton objectives that run per row, and the temporal terms.

    Raises:
        TypeError: For an entry that is neither (naming its position and type).
    """
    per_frame, temporal = [], []
    for k, obj in enumerate(objectives):
        if isinstance(obj, TemporalObjective):
            temporal.append(obj)
        elif isinstance(obj, IKObjective):
            per_frame.append(obj)
        else:
            raise TypeError(f"{who}: objective {k} is a {type(obj).__name__}; pass newton.ik objectives (per frame) and "
                            f"IKObjectiveSmoothness, IKObjectiveVelocityLimit, IKObjectiveFrameAnchor (between frames)")
    return per_frame, temporal


def frame_layout(n_frames, n_problems, fixed_frames, frame_counts, who: str) -> tuple[int, int, np.ndarray, np.ndarray]:
    """``(n_frames, n_problems, frame_counts int32[P], frame_state int32[P*T])``, checked.

    Raises:
        ValueError: For fewer than 2 frames, no problem, a fixed frame out of range or repeated, or a
            frame count outside ``1 .. n_frames`` (naming the problem).
    """
    if isinstance(n_frames, bool) or not isinstance(n_frames, (int, np.integer)) or n_frames < 2:
        raise ValueError(f"{who}: n_frames must be an int >= 2 (a trajectory has at least two frames), got {n_frames!r}")
    if isinstance(n_problems, bool) or not isinstance(n_problems, (int, np.integer)) or n_problems < 1:
        raise ValueError(f"{who}: n_problems must be an int >= 1, got {n_problems!r}")
    T, P = int(n_frames), int(n_problems)
    fixed = [fixed_frames] if isinstance(fixed_frames, (int, np.integer)) else list(fixed_frames or ())
    for f in fixed:
        if isinstance(f, bool) or not isinstance(f, (int, np.integer)) or not 0 <= int(f) < T:
            raise ValueError(f"{who}: fixed frame {f!r} is out of range; frames are 0 .. {T - 1}")
    if len(set(int(f) for f in fixed)) != len(fixed):
        raise ValueError(f"{who}: fixed_frames {fixed} repeats a frame")
    counts = np.full(P, T, np.int32) if frame_counts is None else np.asarray(host(frame_counts)).reshape(-1)
    if counts.shape != (P,) or not np.issubdtype(counts.dtype, np.integer):
        raise ValueError(f"{who}: frame_counts must hold one int per problem ({P}), got shape {counts.shape} of {counts.dtype}")
    bad = np.flatnonzero((counts < 1) | (counts > T))
    if bad.size:
        raise ValueError(f"{who}: frame_counts of problem {int(bad[0])} is {int(counts[bad[0]])}; it must be in 1 .. {T}")
    state = np.full((P, T), kernels.FREE, np.int32)
    state[:, [int(f) for f in fixed]] = kernels.FIXED
    state[np.arange(T)[None, :] >= counts[:, None]] = kernels.PADDED
    return T, P, counts.astype(np.int32), state.reshape(-1)


def check_targets(objectives, n_rows: int, who: str) -> None:
    """Position and rotation targets must hold one entry per row (``n_problems * n_frames``).

    Raises:
        ValueError: Naming the objective, its link and the count found.
    """
    for k, obj in enumerate(objectives):
        if isinstance(obj, (IKObjectivePosition, IKObjectiveRotation)):
            arr = obj.target_positions if isinstance(obj, IKObjectivePosition) else obj.target_rotations
            if len(arr) != n_rows:
                raise ValueError(f"{who}: objective {k} ({type(obj).__name__}, link {obj.link_index}) has {len(arr)} targets; "
                                 f"a trajectory solve needs one per (problem, frame): n_problems * n_frames = {n_rows}, row p * n_frames + t")


class TrajectoryIKDense(IKOptimizerLM):
    """Levenberg-Marquardt over ``n_problems`` trajectories of ``n_frames`` frames, with a block-Thomas
    Cholesky of the block-tridiagonal normal equations on Warp tiles (the native reference). Bad input raises
    ``ValueError`` / ``TypeError`` before any launch, naming the item (frames, counts, targets, objectives, memory).

    Args:
        model, n_frames (``T >= 2``), n_problems (``P``), objectives: the model, frames, trajectories, and Newton per-frame
            objectives with analytic Jacobians (targets ``P * T``: row ``p * T + t``) plus temporal ones (``TemporalObjective``).
        fixed_frames: Held at their input (bit for bit); frame_counts: ``int[P]`` frames per problem (padding after);
            lambda_*, rho_min: Newton's LM parameters per trajectory; memory_budget: bytes (default: CUDA's free memory).

    Attributes:
        kb (``max(1, largest temporal span)``), n_super (``S``), block_width (``m = kb * joint_dof_count``); d_bar ``(P, S, m, m)``, l_bar ``(P, max(S-1, 1),
            m, m)`` (block ``(s+1, s)``), b_bar, x_bar ``(P, S, m)``; lambda_values, trajectory_costs ``(P,)``; costs ``(P*T,)``.
    """

    _trajectory_cache: ClassVar[dict] = {}

    def __new__(cls, model, n_frames, objectives, n_problems=1, *args, **kwargs):
        who = cls.__name__
        T, P, _, _ = frame_layout(n_frames, n_problems, (), None, who)
        per_frame, _ = split_objectives(objectives, who)
        return specialized_instance(cls, model, P * T, per_frame, TrajectoryIKDense._trajectory_cache)

    def __init__(self, model, n_frames: int, objectives, n_problems: int = 1, *, fixed_frames=(0,), frame_counts=None,
                 lambda_initial: float = 0.1, lambda_factor: float = 2.0, lambda_min: float = 1e-5, lambda_max: float = 1e10,
                 rho_min: float = 1e-3, memory_budget: int | None = None):
        who = type(self).__mro__[1].__name__  # the class asked for (its specialised class derives from it)
        T, P, counts, state = frame_layout(n_frames, n_problems, fixed_frames, frame_counts, who)
        objectives = list(objectives)
        per_frame, temporal = split_objectives(objectives, who)
        for k, obj in enumerate(per_frame):
            if not obj.supports_analytic():
                raise ValueError(f"{who}: {type(obj).__name__} (objective {k}) has no analytic Jacobian; the trajectory solver uses Newton's analytic mode")
        for obj in temporal:
            if obj.model is not model:
                raise ValueError(f"{who}: an {obj.name} was built for another model")
        check_targets(per_frame, P * T, who)
        for obj in per_frame:
            if isinstance(obj, IKObjectiveGravityTorque) and obj.model is not model:
                raise ValueError(f"{who}: an {obj.name} was built for another model")
        validate_objectives(model, [o for o in per_frame if not isinstance(o, IKObjectiveGravityTorque)])  # it checks itself when built
        self._temporal_data = [obj.bind(T, P, fixed_frames, model.device, who) for obj in temporal]  # the arrays each launch reads
        self.n_frames, self.n_problems = T, P
        self.all_objectives, self.temporal_objectives = objectives, temporal
        self.smoothness = [o for o in temporal if isinstance(o, IKObjectiveSmoothness)]
        self.kb = max([o.span for o in temporal] + [1])
        self.n_super = -(-T // self.kb)
        self.block_width = self.kb * model.joint_dof_count
        self._check_memory(model, per_frame, memory_budget, who)
        super().__init__(model, P * T, per_frame, lambda_initial, IKJacobianType.ANALYTIC, lambda_factor, lambda_min, lambda_max, rho_min)
        self._alloc_trajectory_buffers(counts, state)

    # -- construction ------------------------------------------------------------------------------
    def storage_bytes(self, n_residuals: int, n_dofs: int) -> int:
        """Bytes of the largest arrays the trajectory solve allocates: the dense per-row Jacobian, the
        superblocks, the step vectors and the temporal residuals and slopes (plus ``_extra_storage_bytes``)."""
        P, T, S, m, D = self.n_problems, self.n_frames, self.n_super, self.block_width, n_dofs
        blocks = P * (S + max(S - 1, 1)) * m * m
        return 4 * (P * T * n_residuals * D + 2 * blocks + 5 * P * S * m + 4 * P * len(self.temporal_objectives) * T * D)

    def _check_memory(self, model, per_frame, memory_budget, who: str) -> None:
        need = self.storage_bytes(sum(o.residual_dim() for o in per_frame), model.joint_dof_count) + self._extra_storage_bytes()
        budget = memory_budget
        if budget is None and model.device.is_cuda:
            budget = model.device.free_memory
        if budget is not None and need > budget:
            raise ValueError(f"{who}: {self.n_problems} trajectories of {self.n_frames} frames need {need / 2**20:.1f} MiB "
                             f"(superblocks of width {self.block_width}, {self.n_super} per trajectory), over the memory budget of "
                             f"{budget / 2**20:.1f} MiB; solve fewer problems or frames at once")

    def _extra_storage_bytes(self) -> int:
        """Bytes a subclass's linear solver adds (the native factor workspaces: ``L``, ``W^T``, ``y``)."""
        P, S, m = self.n_problems, self.n_super, self.block_width
        return 4 * (P * (S + max(S - 1, 1)) * m * m + P * S * m)

    def _alloc_trajectory_buffers(self, counts: np.ndarray, state: np.ndarray) -> None:
        dev, P, T, S, m, D = self.device, self.n_problems, self.n_frames, self.n_super, self.block_width, self.n_dofs
        K = len(self.temporal_objectives)
        self.frame_counts = wp.array(counts, dtype=wp.int32, device=dev)
        self.frame_state = wp.array(state, dtype=wp.int32, device=dev)
        self._dof_coord = wp.array(scalar_dof_coordinates(self.model) if K else np.full(D, -1, np.int32), dtype=wp.int32, device=dev)
        coef = np.zeros((max(K, 1), MAX_WIDTH), np.float32)
        width = np.zeros(max(K, 1), np.int32)
        for k, obj in enumerate(self.temporal_objectives):
            coef[k, : obj.width] = obj.coefficients()
            width[k] = obj.width
        self._coef = wp.array(coef, dtype=wp.float32, device=dev)
        self._width = wp.array(width, dtype=wp.int32, device=dev)
        self.temporal = wp.zeros((P, max(K, 1), T, D), dtype=wp.float32, device=dev)
        self.temporal_proposed = wp.zeros_like(self.temporal)
        self.temporal_slope = wp.zeros_like(self.temporal)  # Jacobian of temporal[p, k, t, d] on frame t + i: slope * coef[k, i]
        self._slope_proposed = wp.zeros_like(self.temporal)
        self.d_bar = wp.zeros((P, S, m, m), dtype=wp.float32, device=dev)
        self.l_bar = wp.zeros((P, max(S - 1, 1), m, m), dtype=wp.float32, device=dev)
        self.b_bar = wp.zeros((P, S, m), dtype=wp.float32, device=dev)
        self.x_bar = wp.zeros((P, S, m), dtype=wp.float32, device=dev)
        self.lambda_values = wp.zeros(P, dtype=wp.float32, device=dev)
        self.accept_flags = wp.zeros(P, dtype=wp.int32, device=dev)
        self.pred_reduction = wp.zeros(P, dtype=wp.float32, device=dev)
        self.trajectory_costs = wp.zeros(P, dtype=wp.float32, device=dev)
        self.trajectory_costs_proposed = wp.zeros(P, dtype=wp.float32, device=dev)
        self._init_linear_solver()

    def _init_linear_solver(self) -> None:
        """The native solver's workspaces and kernel (``_solve_banded``)."""
        dev, P, S, m = self.device, self.n_problems, self.n_super, self.block_width
        self._L = wp.zeros((P, S, m, m), dtype=wp.float32, device=dev)
        self._Wt = wp.zeros((P, max(S - 1, 1), m, m), dtype=wp.float32, device=dev)
        self._y = wp.zeros((P, S, m, 1), dtype=wp.float32, device=dev)
        self._thomas = kernels.thomas_kernel(m)
        self._b4, self._x4 = self.b_bar.reshape((P, S, m, 1)), self.x_bar.reshape((P, S, m, 1))  # the kernel's (m, 1) tile views

    # -- the LM iteration --------------------------------------------------------------------------
    def step(self, joint_q_in, joint_q_out, iterations: int = DEFAULT_ITERATIONS, step_size: float = 1.0) -> None:
        """Run ``iterations`` LM iterations on ``joint_q_in`` ``(n_problems * n_frames, joint_coord_count)``
        into ``joint_q_out`` (may alias it); fixed and padded rows are copied unchanged."""
        super().step(joint_q_in, joint_q_out, iterations=iterations, step_size=step_size)

    def _temporal_residuals(self, joint_q, out, slope) -> None:
        for k, (obj, data) in enumerate(zip(self.temporal_objectives, self._temporal_data)):
            obj.launch(data, joint_q, self.frame_counts, self.n_frames, k, out, slope, self.device)

    def _costs(self, residuals, temporal, out) -> None:
        wp.launch_tiled(kernels.trajectory_costs, dim=[self.n_problems], inputs=[residuals, temporal, self.frame_state, self.n_frames,
                                                                                   self.n_residuals], outputs=[out],
                        block_dim=REDUCE_BLOCK_DIM, device=self.device)

    def _evaluate(self, joint_q, residuals, temporal, costs, slope=None) -> None:
        """Kinematics, per-frame and temporal residuals (and slopes: ``temporal_slope`` unless given), and
        the trajectory costs at ``joint_q``."""
        self._residuals_analytic(self._ctx_solver(joint_q, residuals=residuals))
        self._temporal_residuals(joint_q, temporal, self.temporal_slope if slope is None else slope)
        self._costs(residuals, temporal, costs)

    def assemble(self) -> None:
        """``d_bar``, ``l_bar``, ``b_bar`` from the Jacobian and residuals of the current rows."""
        P, S, kb, D = self.n_problems, self.n_super, self.kb, self.n_dofs
        self.l_bar.zero_()
        if kb > 1:
            self.d_bar.zero_()
        wp.launch(kernels.frame_blocks, dim=(P, S * kb, D, D), inputs=[self.jacobian, self.residuals, self.frame_state, self.lambda_values,
                                                                       self.n_frames, kb, D, self.n_residuals],
                  outputs=[self.d_bar, self.b_bar], device=self.device)
        if self.temporal_objectives:
            wp.launch(kernels.temporal_blocks, dim=(P, self.n_frames, D),
                      inputs=[self.temporal, self.temporal_slope, self._coef, self._width, len(self.temporal_objectives), self.frame_counts,
                              self.frame_state,
                              self._dof_coord, self.n_frames, kb, D], outputs=[self.d_bar, self.l_bar, self.b_bar], device=self.device)

    def _solve_banded(self) -> None:
        """``x_bar = -(d_bar, l_bar)^-1 b_bar``: block Thomas on tiles, one block per trajectory."""
        wp.launch_tiled(self._thomas, dim=[self.n_problems], inputs=[self.d_bar, self.l_bar, self._b4, self.n_super, self._L, self._Wt, self._y],
                        outputs=[self._x4], block_dim=THOMAS_BLOCK_DIM, device=self.device)

    def _step(self, joint_q, step_size: float = 1.0, iteration: int = 0) -> None:
        """One LM iteration, per trajectory: linearize at ``joint_q`` (kinematics refreshed, so J and r
        agree after a rejected step), assemble, solve, integrate, and accept by Newton's ratio test."""
        del iteration  # every iteration linearizes at the current coordinates
        dev = self.device
        self._evaluate(joint_q, self.residuals, self.temporal, self.trajectory_costs)
        ctx = self._ctx_solver(joint_q)
        self._jacobian_at(ctx)
        self.assemble()
        self._solve_banded()
        wp.launch_tiled(kernels.predicted_reduction, dim=[self.n_problems], inputs=[self.x_bar, self.b_bar, self.lambda_values],
                        outputs=[self.pred_reduction], block_dim=REDUCE_BLOCK_DIM, device=dev)
        wp.launch(kernels.scatter_step, dim=(self.n_batch, self.n_dofs), inputs=[self.x_bar, self.frame_state, self.n_frames, self.kb, self.n_dofs],
                  outputs=[self.dq_dof], device=dev)
        self._integrate_dq(joint_q, dq_in=self.dq_dof, joint_q_out=self.joint_q_proposed, joint_qd_out=self.qd_zero, step_size=step_size)
        wp.launch(kernels.keep_held_rows, dim=(self.n_batch, self.n_coords), inputs=[self.frame_state, joint_q], outputs=[self.joint_q_proposed],
                  device=dev)
        self._evaluate(self.joint_q_proposed, self.residuals_proposed, self.temporal_proposed, self.trajectory_costs_proposed,
                       slope=self._slope_proposed)
        wp.launch(accept_reject, dim=self.n_problems, inputs=[self.trajectory_costs, self.trajectory_costs_proposed, self.pred_reduction,
                                                              self.rho_min], outputs=[self.accept_flags], device=dev)
        wp.launch(kernels.accept_rows, dim=self.n_batch, inputs=[self.accept_flags, self.n_frames, self.joint_q_proposed, self.residuals_proposed,
                                                                 self.temporal_proposed], outputs=[joint_q, self.residuals, self.temporal], device=dev)
        wp.launch(kernels.update_trajectories, dim=self.n_problems, inputs=[self.accept_flags, self.trajectory_costs_proposed, self.lambda_factor,
                                                                            self.lambda_min, self.lambda_max],
                  outputs=[self.trajectory_costs, self.lambda_values], device=dev)

    def compute_costs(self, joint_q):
        """Each trajectory's cost at ``joint_q`` ``(n_problems * n_frames, joint_coord_count)``: Newton's
        ``sum r^2`` over its frames (before its count) plus its temporal residuals; ``(n_problems,)``.
        ``costs`` holds the per-row part, as ``IKOptimizerLM.compute_costs`` returns it."""
        self._evaluate(joint_q, self.residuals, self.temporal, self.trajectory_costs)
        wp.launch(row_costs, dim=self.n_batch, inputs=[self.residuals, self.n_residuals], outputs=[self.costs], device=self.device)
        return self.trajectory_costs

