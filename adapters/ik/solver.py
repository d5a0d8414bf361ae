"""Batched multi-start IK: Newton's ``IKSolver`` with either optimizer and the paper's protocol sampler,
the registry's factories, and ``solve`` from target arrays.

``MultiStartIK`` subclasses ``newton.ik.IKSolver`` (its seed pulling, per-problem best-cost selection
and gather) for the paper's protocol: 17 starts per problem (the nominal pose and 16 uniform within
the joint limits), 24 LM iterations, best start by cost, with either optimizer (``solver="branch"`` or
``"native"``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import newton_branch as br

from ._newton import IKJacobianType, IKOptimizer, IKOptimizerLM, IKSolver, pull_seed
from .model import SAMPLE_SPAN, SCALAR_JOINTS, joint_of, locked_dof_mask, resolve_locked_joints
from .objectives import IKObjectivePosture, make_objectives, validate_objectives
from .optimizer import IKOptimizerBranch

BRANCH_OPTIONS = ("order", "schedule", "schedule_options", "specialize")  # MultiStartIK(solver="branch", **options)
NATIVE_OPTIONS = ("jacobian_mode",)  # MultiStartIK(solver="native", **options)


@wp.kernel
def _sample_starts(
    joint_q_in: wp.array2d(dtype=wp.float32),
    n_seeds: int,
    keep_first: int,
    lower: wp.array(dtype=wp.float32),
    upper: wp.array(dtype=wp.float32),
    sampled: wp.array(dtype=wp.int32),
    base_seed: wp.array(dtype=wp.uint32),
    joint_q_out: wp.array2d(dtype=wp.float32),
):
    """Starts ``(n_problems * n_seeds, n_coords)``: coordinate ``c`` of seed ``s`` is uniform in
    ``[lower_c, upper_c)`` where ``sampled[c]`` (and not ``s == 0`` with ``keep_first``), else the input's."""
    e = wp.tid()
    p = e // n_seeds
    s = e - p * n_seeds
    n = joint_q_in.shape[1]
    for c in range(n):
        v = joint_q_in[p, c]
        if sampled[c] != 0 and (keep_first == 0 or s != 0):
            state = wp.rand_init(wp.int32(base_seed[0]), e * n + c)
            v = lower[c] + wp.randf(state) * (upper[c] - lower[c])
        joint_q_out[e, c] = v


class MultiStartIK(IKSolver):
    """Batched multi-start IK: Newton's ``IKSolver`` with either optimizer and the paper's sampler.

    ``n_problems`` problems x ``starts`` starts run ``iterations`` LM iterations each; the best start
    per problem by cost is kept (``IKSolver.step``'s selection). The sampler draws, per problem, seed
    0 as the input pose (``sampler="protocol"``; ``"uniform"`` samples it too) and the others uniform
    within the joint limits. Locked joints, unbounded and multi-coordinate (free, ball) joints keep the
    input's coordinates (Newton's uniform sampler would zero a free root's quaternion).

    Args:
        model: The Newton model.
        n_problems: Problems solved together (the objectives' targets have this length).
        objectives: Newton IK objectives (see ``IKOptimizerBranch``).
        solver: ``"branch"`` (``IKOptimizerBranch``) or ``"native"`` (``IKOptimizerLM``).
        starts: Starts per problem.
        iterations: LM iterations per solve.
        sampler: ``"protocol"`` or ``"uniform"``.
        rng_seed: Seed of the sampler.
        locked_joints: Joint names or indices held fixed (branch: removed from the solve; native:
            Newton's ``joint_dof_mask``).
        posture_weights, rest_pose: Per-dof weights and rest ``joint_q`` of a posture objective
            (``IKObjectivePosture``, appended to the objectives); rest defaults to ``model.joint_q``.
        lambda_initial, lambda_factor, lambda_min, lambda_max, rho_min: LM parameters.
        **options: Branch: ``order``, ``schedule``, ``schedule_options``, ``specialize``; native: ``jacobian_mode``
            (default analytic).
    """

    def __init__(self, model, n_problems: int, objectives, *, solver: str = "branch", starts: int = 17, iterations: int = 24,
                 sampler: str = "protocol", rng_seed: int = 12345, locked_joints=None, posture_weights=None, rest_pose=None,
                 lambda_initial: float = 0.1, lambda_factor: float = 2.0, lambda_min: float = 1e-5, lambda_max: float = 1e10,
                 rho_min: float = 1e-3, **options):
        self._impl = None  # IKSolver.__getattr__ forwards to it
        if solver not in ("branch", "native"):
            raise ValueError(f"MultiStartIK: solver {solver!r}; choose 'branch' or 'native'")
        if sampler not in ("protocol", "uniform"):
            raise ValueError(f"MultiStartIK: sampler {sampler!r}; choose 'protocol' (input pose + uniform) or 'uniform'")
        if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
            raise ValueError(f"MultiStartIK: starts must be a positive int, got {starts!r}")
        allowed = set({"branch": BRANCH_OPTIONS, "native": NATIVE_OPTIONS}[solver])
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise TypeError(f"MultiStartIK(solver={solver!r}): unknown option(s) {', '.join(unknown)}; it takes {', '.join(sorted(allowed))}")
        objectives = list(objectives)
        if posture_weights is not None:
            objectives.append(IKObjectivePosture(model.joint_q if rest_pose is None else rest_pose, posture_weights))
        elif rest_pose is not None:
            raise ValueError("MultiStartIK: rest_pose needs posture_weights")
        validate_objectives(model, objectives)
        locked = resolve_locked_joints(model, locked_joints)

        self.model, self.device, self.objectives = model, model.device, objectives
        self.optimizer_type, self.sampler, self.solver_name = IKOptimizer.LM, sampler, solver
        self.n_problems, self.n_seeds, self.n_expanded = n_problems, starts, n_problems * starts
        self.n_coords, self.iterations = model.joint_coord_count, iterations
        self.noise_std = 0.0
        self._rng_seed = np.uint32(rng_seed)
        dev = self.device
        self.joint_q_expanded = wp.zeros((self.n_expanded, self.n_coords), dtype=wp.float32, device=dev)
        self.best_indices = wp.zeros(n_problems, dtype=wp.int32, device=dev)
        self._seed_state = wp.array(np.array([self._rng_seed], dtype=np.uint32), dtype=wp.uint32, device=dev)
        self._seed_tmp = wp.zeros(1, dtype=wp.uint32, device=dev)
        self.problem_idx_expanded = wp.array(np.repeat(np.arange(n_problems, dtype=np.int32), starts), dtype=wp.int32, device=dev)
        self._build_sampler(locked)

        lm = {"lambda_initial": lambda_initial, "lambda_factor": lambda_factor, "lambda_min": lambda_min, "lambda_max": lambda_max,
              "rho_min": rho_min}
        if solver == "branch":
            self._impl = IKOptimizerBranch(model, self.n_expanded, objectives, problem_idx=self.problem_idx_expanded,
                                           locked_joints=[joint_of(model, b) for b in locked], **lm, **options)
        else:
            mask = None
            if locked:
                mask = wp.array(locked_dof_mask(model, [joint_of(model, b) for b in locked]), dtype=wp.bool, device=dev)
            mode = options.get("jacobian_mode", IKJacobianType.ANALYTIC)
            self._impl = IKOptimizerLM(model, self.n_expanded, objectives, problem_idx=self.problem_idx_expanded,
                                       jacobian_mode=IKJacobianType(mode), joint_dof_mask=mask, **lm)
        self.costs_expanded = self._impl.costs
        self.best_costs = wp.zeros(n_problems, dtype=wp.float32, device=dev)

    def _build_sampler(self, locked):
        full = br.Articulation.from_newton(self.model)
        q_start = self.model.joint_q_start.numpy()
        body_joint = {int(c): j for j, c in enumerate(self.model.joint_child.numpy())}
        lo_d, hi_d = self.model.joint_limit_lower.numpy(), self.model.joint_limit_upper.numpy()
        lower = np.zeros(self.n_coords, np.float32)
        upper = np.zeros(self.n_coords, np.float32)
        sampled = np.zeros(self.n_coords, np.int32)
        for b in range(full.n_bodies):
            if b in locked or full.joint_types[b] not in SCALAR_JOINTS:
                continue
            c0 = int(q_start[body_joint[b]])
            for k in range(full.dof_width[b]):
                d = full.dof_start[b] + k
                lo, hi = float(lo_d[d]), float(hi_d[d])
                if np.isfinite(lo) and np.isfinite(hi) and 0.0 <= hi - lo < SAMPLE_SPAN:
                    lower[c0 + k], upper[c0 + k], sampled[c0 + k] = lo, hi, 1
                elif full.joint_types[b] == "revolute":  # no limits: one full turn
                    lower[c0 + k], upper[c0 + k], sampled[c0 + k] = -np.pi, np.pi, 1
        self._lower = wp.array(lower, dtype=wp.float32, device=self.device)
        self._upper = wp.array(upper, dtype=wp.float32, device=self.device)
        self._sampled = wp.array(sampled, dtype=wp.int32, device=self.device)

    def _sample(self, joint_q_in) -> None:
        wp.launch(pull_seed, dim=1, inputs=[self._seed_state], outputs=[self._seed_tmp], device=self.device)
        wp.launch(_sample_starts, dim=self.n_expanded, device=self.device,
                  inputs=[joint_q_in, self.n_seeds, int(self.sampler == "protocol"), self._lower, self._upper, self._sampled, self._seed_tmp],
                  outputs=[self.joint_q_expanded])

    def step(self, joint_q_in, joint_q_out, iterations: int | None = None, step_size: float = 1.0) -> None:
        """``IKSolver.step`` (sample, reset, optimize, cost, select); ``iterations`` defaults to the constructor's.
        Also writes each problem's selected cost into ``best_costs``."""
        super().step(joint_q_in, joint_q_out, iterations=self.iterations if iterations is None else iterations, step_size=step_size)
        wp.launch(_best_costs, dim=self.n_problems, device=self.device,
                  inputs=[self.costs_expanded, self.best_indices, self.n_seeds], outputs=[self.best_costs])

    def solve(self, joint_q_in, joint_q_out=None):
        """Run ``step`` from ``joint_q_in`` (``(n_problems, n_coords)``, array-like); returns ``joint_q_out``."""
        if not isinstance(joint_q_in, wp.array):
            joint_q_in = wp.array(np.ascontiguousarray(joint_q_in, dtype=np.float32), dtype=wp.float32, device=self.device)
        if joint_q_out is None:
            joint_q_out = wp.zeros((self.n_problems, self.n_coords), dtype=wp.float32, device=self.device)
        self.step(joint_q_in, joint_q_out)
        return joint_q_out


@wp.kernel
def _best_costs(costs: wp.array(dtype=wp.float32), best: wp.array(dtype=wp.int32), n_seeds: int, out: wp.array(dtype=wp.float32)):
    p = wp.tid()
    if n_seeds == 1:
        out[p] = costs[p]
    else:
        out[p] = costs[p * n_seeds + best[p]]


@dataclass
class IKResult:
    """A multi-start solve: ``joint_q`` ``(n_problems, n_coords)``, best ``costs`` ``(n_problems,)`` (numpy), and the solver."""

    joint_q: np.ndarray
    costs: np.ndarray
    solver: MultiStartIK


def solve(model, links, positions, rotations=None, *, solver: str = "branch", joint_q=None, starts: int = 17, iterations: int = 24,
          offsets=None, rotation_offsets=None, position_weight: float = 1.0, rotation_weight: float = 1.0,
          limit_weight: float | None = 10.0, **kwargs) -> IKResult:
    """Multi-start IK of ``n`` problems (paper protocol): targets as in ``make_objectives``, the
    solver picked by name from ``newton_branch.registry`` (``"branch"``, ``"native"``, ...).

    Args:
        joint_q: Nominal pose per problem ``(n, n_coords)`` or ``(n_coords,)`` (default ``model.joint_q``).
        **kwargs: Passed to the factory (``locked_joints``, ``posture_weights``, ``rest_pose``,
            ``rng_seed``, ``sampler``, solver options).
    """
    from newton_branch import registry

    objectives = make_objectives(model, links, positions, rotations, offsets=offsets, rotation_offsets=rotation_offsets,
                                 position_weight=position_weight, rotation_weight=rotation_weight, limit_weight=limit_weight)
    n = np.asarray(positions).shape[0]
    q0 = model.joint_q.numpy() if joint_q is None else np.asarray(joint_q, np.float32)
    q0 = np.ascontiguousarray(np.broadcast_to(q0, (n, model.joint_coord_count)), dtype=np.float32)
    ms = registry.get("ik", solver)(model, n, objectives, starts=starts, iterations=iterations, **kwargs)
    out = ms.solve(q0)
    return IKResult(out.numpy().copy(), ms.best_costs.numpy().copy(), ms)


def branch_factory(model, n_problems: int, objectives, **kwargs) -> MultiStartIK:
    """``MultiStartIK(model, n_problems, objectives, solver="branch", **kwargs)``."""
    return MultiStartIK(model, n_problems, objectives, solver="branch", **kwargs)


def native_factory(model, n_problems: int, objectives, **kwargs) -> MultiStartIK:
    """``MultiStartIK(model, n_problems, objectives, solver="native", **kwargs)``: Newton's ``IKOptimizerLM``."""
    return MultiStartIK(model, n_problems, objectives, solver="native", **kwargs)
