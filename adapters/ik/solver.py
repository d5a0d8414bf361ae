"""Batched multi-seed IK with Newton's ``IKSolver`` signature: ``IKSolverBranch`` (``IKOptimizerBranch``
inside), ``IKSolverNative`` (Newton's ``IKSolver`` plus the protocol sampler), and ``solve`` from
target arrays.

Both take ``newton.ik.IKSolver``'s exact signature (``IKSolverBranch``: then its own keywords,
docs/design.md "The registry's kinds") and run ``IKSolver.step(joint_q_in, joint_q_out, iterations=,
step_size=)``. The paper's benchmark protocol is one more sampler value, ``sampler="protocol"`` with
``n_seeds=17`` (and ``iterations=24``): seed 0 of each problem is its input pose, the others uniform within
the joint limits; held dofs, unbounded coordinates and free/ball joints keep the input's coordinates
(Newton's uniform sampler would zero a free root's quaternion). Both solvers draw the same seeds; each
problem's best cost after ``step`` is ``metrics.best_costs(solver)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.newton_ik._newton import IKJacobianType, IKOptimizer, IKOptimizerLBFGS, IKOptimizerLM, IKSampler, IKSolver, enum_of, newton_error, pull_seed
from newton_branch.newton_ik.model import SAMPLE_SPAN, SCALAR_JOINTS, check_joint_dof_mask, held_dofs
from newton_branch.newton_ik.objectives import make_objectives
from newton_branch.runtime import background

from .metrics import best_costs
from .optimizer import IKOptimizerBranch, jacobian_mode_of
from .setup import IKSetup

PROTOCOL = "protocol"  # the paper's sampler: the input pose + uniform within the limits
SAMPLERS = (*(s.value for s in IKSampler), PROTOCOL)  # "none", "gauss", "roberts", "uniform", "protocol"
BRANCH_KEYWORDS = ("locked_joints", "order", "schedule", "schedule_options", "specialize", "tuning_cache", "compile")  # IKSolverBranch's own
NATIVE_OPTIONS = ("jacobian_mode",)  # the IKSolver keyword a scene's [solver_options] may set, for either solver
BRANCH_OPTIONS = (*NATIVE_OPTIONS, "order", "schedule", "schedule_options", "specialize", "tuning_cache", "compile")  # ... and branch's own


@wp.kernel
def _sample_starts(
    joint_q_in: wp.array2d(dtype=wp.float32),
    n_seeds: int,
    lower: wp.array(dtype=wp.float32),
    upper: wp.array(dtype=wp.float32),
    sampled: wp.array(dtype=wp.int32),
    base_seed: wp.array(dtype=wp.uint32),
    joint_q_out: wp.array2d(dtype=wp.float32),
):
    """The protocol's seeds ``(n_problems * n_seeds, n_coords)``: coordinate ``c`` of seed ``s > 0`` is
    uniform in ``[lower_c, upper_c)`` where ``sampled[c]``; seed 0 and the other coordinates are the input's."""
    e = wp.tid()
    p = e // n_seeds
    s = e - p * n_seeds
    n = joint_q_in.shape[1]
    for c in range(n):
        v = joint_q_in[p, c]
        if sampled[c] != 0 and s != 0:
            state = wp.rand_init(wp.int32(base_seed[0]), e * n + c)
            v = lower[c] + wp.randf(state) * (upper[c] - lower[c])
        joint_q_out[e, c] = v


@wp.kernel
def _keep_input(joint_q_in: wp.array2d(dtype=wp.float32), n_seeds: int, coords: wp.array(dtype=wp.int32),
                joint_q_out: wp.array2d(dtype=wp.float32)):
    """The coordinates ``coords`` of every seed back to its problem's input (held dofs after Newton's samplers)."""
    e, k = wp.tid()
    c = coords[k]
    joint_q_out[e, c] = joint_q_in[e // n_seeds, c]


def sampler_of(sampler, who: str):
    """``sampler`` as an ``IKSampler``, or ``PROTOCOL`` (seed 0 the input pose, the others uniform within
    the joint limits); a ``ValueError`` names the values."""
    return enum_of(IKSampler, sampler, who, "sampler", extra=(PROTOCOL,))


def _check_counts(n_problems, n_seeds, sampler, who: str) -> None:
    """``IKSolver``'s checks of ``n_seeds`` with its messages (``newton_error``), and whole numbers for both counts."""
    for name, value in (("n_problems", n_problems), ("n_seeds", n_seeds)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{who}: {name} must be an int >= 1, got {value!r}")
        if value < 1:
            detail = f"{who}: {name} must be an int >= 1, got {value!r}"
            if name == "n_seeds":
                raise newton_error("n_seeds must be >= 1", detail)
            raise ValueError(detail)
    if sampler is IKSampler.NONE and n_seeds != 1:
        raise newton_error("sampler 'none' requires n_seeds == 1",
                           f"{who}: got n_seeds={n_seeds}; pick a sampler ('gauss', 'roberts', 'uniform', 'protocol') for several seeds")


class _Sampling:
    """What ``IKSolverBranch`` and ``IKSolverNative`` add to ``IKSolver``'s sampling: the protocol sampler,
    and held dofs kept at the input after Newton's samplers (``IKSolverBranch``)."""

    _keep_coords = None  # coordinates restored to the input after Newton's samplers, or None

    def _init_frontend(self, model, n_problems, objectives, optimizer, sampler, n_seeds, noise_std, rng_seed) -> None:
        """``IKSolver.__init__`` up to the optimizer (Newton 1.8.0): the same attributes, names and shapes."""
        self.model = model
        self.device = model.device
        self.objectives = objectives
        self.optimizer_type = optimizer
        self.sampler = sampler
        self.n_problems = int(n_problems)
        self.n_seeds = int(n_seeds)
        self.n_expanded = self.n_problems * self.n_seeds
        self.n_coords = model.joint_coord_count
        self.noise_std = noise_std
        self._rng_seed = np.uint32(rng_seed)
        dev = self.device
        self.joint_q_expanded = wp.zeros((self.n_expanded, self.n_coords), dtype=wp.float32, device=dev)
        self.best_indices = wp.zeros(self.n_problems, dtype=wp.int32, device=dev)
        self._seed_state = wp.array(np.array([self._rng_seed], dtype=np.uint32), dtype=wp.uint32, device=dev)
        self._seed_tmp = wp.zeros(1, dtype=wp.uint32, device=dev)
        self.problem_idx_expanded = wp.array(np.repeat(np.arange(self.n_problems, dtype=np.int32), self.n_seeds), dtype=wp.int32, device=dev)
        lower = model.joint_limit_lower.numpy()[: self.n_coords].astype(np.float32)
        upper = model.joint_limit_upper.numpy()[: self.n_coords].astype(np.float32)
        bounded = (np.isfinite(lower) & np.isfinite(upper) & (np.abs(upper - lower) < 1.0e5)).astype(np.int32)
        self.joint_lower = wp.array(np.where(bounded, lower, 0.0).astype(np.float32), dtype=wp.float32, device=dev)
        self.joint_upper = wp.array(np.where(bounded, upper, 0.0).astype(np.float32), dtype=wp.float32, device=dev)
        self.joint_bounded = wp.array(bounded, dtype=wp.int32, device=dev)
        self.roberts_basis = None
        if sampler is IKSampler.ROBERTS:
            self.roberts_basis = wp.array(self._compute_roberts_basis(self.n_coords), dtype=wp.float32, device=dev)

    def _init_holding(self, held: np.ndarray) -> None:
        """The protocol sampler's ranges (``_protocol_lower``, ``_protocol_upper``, ``_protocol_sampled``, per
        coordinate) and, after Newton's samplers, the coordinates of held dofs (``held``, ``[joint_dof_count]``)."""
        model = self.model
        full = br.Articulation.from_newton(model)
        q_start = model.joint_q_start.numpy()
        body_joint = {int(c): j for j, c in enumerate(model.joint_child.numpy())}
        lo_d, hi_d = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
        lower = np.zeros(self.n_coords, np.float32)
        upper = np.zeros(self.n_coords, np.float32)
        sampled = np.zeros(self.n_coords, np.int32)
        keep = []
        for b in range(full.n_bodies):
            s, w = full.dof_start[b], full.dof_width[b]
            if not w:
                continue
            j = body_joint[b]
            c0 = int(q_start[j])
            if held[s : s + w].all():
                keep.extend(range(c0, int(q_start[j + 1])))
                continue
            if full.joint_types[b] not in SCALAR_JOINTS:  # free, ball: partial holds are refused
                continue
            for k in range(w):
                d = s + k
                if held[d]:
                    keep.append(c0 + k)
                    continue
                lo, hi = float(lo_d[d]), float(hi_d[d])
                if np.isfinite(lo) and np.isfinite(hi) and 0.0 <= hi - lo < SAMPLE_SPAN:
                    lower[c0 + k], upper[c0 + k], sampled[c0 + k] = lo, hi, 1
                elif full.joint_types[b] == "revolute":  # no limits: one full turn
                    lower[c0 + k], upper[c0 + k], sampled[c0 + k] = -np.pi, np.pi, 1
        dev = self.device
        self._protocol_lower = wp.array(lower, dtype=wp.float32, device=dev)
        self._protocol_upper = wp.array(upper, dtype=wp.float32, device=dev)
        self._protocol_sampled = wp.array(sampled, dtype=wp.int32, device=dev)
        self._keep_coords = wp.array(np.asarray(keep, np.int32), dtype=wp.int32, device=dev) if keep else None

    def _sample(self, joint_q_in) -> None:
        """``IKSolver._sample``, with the protocol sampler; held dofs keep the input after Newton's samplers."""
        if self.sampler == PROTOCOL:
            wp.launch(pull_seed, dim=1, inputs=[self._seed_state], outputs=[self._seed_tmp], device=self.device)
            wp.launch(_sample_starts, dim=self.n_expanded, device=self.device,
                      inputs=[joint_q_in, self.n_seeds, self._protocol_lower, self._protocol_upper, self._protocol_sampled,
                              self._seed_tmp],
                      outputs=[self.joint_q_expanded])
            return
        IKSolver._sample(self, joint_q_in)
        if self._keep_coords is not None and self.sampler is not IKSampler.NONE:
            wp.launch(_keep_input, dim=(self.n_expanded, self._keep_coords.shape[0]), device=self.device,
                      inputs=[joint_q_in, self.n_seeds, self._keep_coords], outputs=[self.joint_q_expanded])


class IKSolverBranch(_Sampling, IKSolver):
    """``newton.ik.IKSolver`` with ``IKOptimizerBranch`` as its LM optimizer.

    Takes ``IKSolver``'s exact signature and defaults, then ``locked_joints``, ``order``, ``schedule``, ``schedule_options``,
    ``specialize``, ``tuning_cache``, ``compile`` (``IKOptimizerBranch``'s; ``configuration``, ``pending``, ``wait_compiled``,
    ``on_switch`` and ``report`` are its too: the background compile). ``step``
    is ``IKSolver``'s: ``n_problems`` x ``n_seeds`` seeds, the best per problem into ``joint_q_out``
    (``(n_problems, joint_coord_count)``); ``costs`` ``[n_problems * n_seeds]``; other attributes are the optimizer's.
    ``optimizer``: ``"lm"`` only; ``sampler``: Newton's or ``"protocol"``; ``joint_dof_mask`` (``True`` = optimized)
    and ``locked_joints`` may go with any sampler (held coordinates stay the input's); L-BFGS parameters unused.

    Raises:
        ValueError: Before any kernel launch, naming the argument: an unknown ``optimizer``, ``jacobian_mode`` or
            ``sampler``, bad ``n_seeds``, a bad ``joint_dof_mask``, locked joint or objective (``IKSetup.build``).
        NotImplementedError: For ``optimizer="lbfgs"``.
    """

    def __init__(
        self,
        model,
        n_problems: int,
        objectives,
        *,
        optimizer: IKOptimizer | str = IKOptimizer.LM,
        jacobian_mode: IKJacobianType | str = IKJacobianType.AUTODIFF,
        sampler: IKSampler | str = IKSampler.NONE,
        n_seeds: int = 1,
        noise_std: float = 0.1,
        rng_seed: int = 12345,
        lambda_initial: float = 0.1,
        lambda_factor: float = 2.0,
        lambda_min: float = 1e-5,
        lambda_max: float = 1e10,
        rho_min: float = 1e-3,
        joint_dof_mask=None,
        history_len: int = 10,
        h0_scale: float = 1.0,
        line_search_alphas=None,
        wolfe_c1: float = 1e-4,
        wolfe_c2: float = 0.9,
        locked_joints=None,
        order: str | None = "auto",
        schedule: str | None = "auto",
        schedule_options: dict | None = None,
        specialize: bool | None = None,
        tuning_cache=None,
        compile: str = "background",  # noqa: A002 - the issue's keyword
    ) -> None:
        self._impl = None  # IKSolver.__getattr__ forwards to it
        who = "IKSolverBranch"
        background.mode_of(compile, who)
        optimizer = enum_of(IKOptimizer, optimizer, who, "optimizer")
        if optimizer is not IKOptimizer.LM:
            raise NotImplementedError(f"{who}: optimizer {optimizer.value!r} is not supported: IKSolverBranch runs Levenberg-Marquardt "
                                      f"(optimizer='lm') with generated kernels; for L-BFGS use newton.ik.IKSolver")
        jacobian_mode = jacobian_mode_of(jacobian_mode, who)
        sampler = sampler_of(sampler, who)
        _check_counts(n_problems, n_seeds, sampler, who)
        setup = IKSetup.build(model, objectives, joint_dof_mask, locked_joints, who)  # checked once, handed down
        self._init_frontend(model, n_problems, list(setup.objectives), optimizer, sampler, n_seeds, noise_std, rng_seed)
        self._init_holding(setup.held)
        self._impl = IKOptimizerBranch(model, self.n_expanded, setup, lambda_initial, jacobian_mode, lambda_factor, lambda_min,
                                       lambda_max, rho_min, problem_idx=self.problem_idx_expanded, order=order, schedule=schedule,
                                       schedule_options=schedule_options, specialize=specialize, tuning_cache=tuning_cache,
                                       compile=compile)
        self.costs_expanded = self._impl.costs

    def on_switch(self, callback):
        """Call ``callback(self)`` right after the switch to the chosen configuration (``IKOptimizerBranch.on_switch``:
        e.g. to recapture a CUDA graph, which keeps the kernels it captured). Returns ``callback``."""
        self._impl.on_switch(lambda _optimizer: callback(self))
        return callback


class IKSolverNative(_Sampling, IKSolver):
    """``newton.ik.IKSolver`` plus the protocol sampler, and nothing else: the registry's ``"native"``.

    Same signature and behaviour as ``IKSolver`` (for Newton's samplers it is ``IKSolver``'s own
    construction). ``sampler="protocol"`` draws the seeds ``IKSolverBranch`` draws (seed 0 the input,
    the others uniform within the limits) and, as it keeps masked dofs at the input, may be combined
    with ``joint_dof_mask`` (``IKSolver`` allows the mask only with sampler ``"none"``).

    Raises:
        ValueError: For an unknown ``sampler`` (naming it and the supported values) and as ``IKSolver``.
    """

    def __init__(
        self,
        model,
        n_problems: int,
        objectives,
        *,
        optimizer: IKOptimizer | str = IKOptimizer.LM,
        jacobian_mode: IKJacobianType | str = IKJacobianType.AUTODIFF,
        sampler: IKSampler | str = IKSampler.NONE,
        n_seeds: int = 1,
        noise_std: float = 0.1,
        rng_seed: int = 12345,
        lambda_initial: float = 0.1,
        lambda_factor: float = 2.0,
        lambda_min: float = 1e-5,
        lambda_max: float = 1e10,
        rho_min: float = 1e-3,
        joint_dof_mask=None,
        history_len: int = 10,
        h0_scale: float = 1.0,
        line_search_alphas=None,
        wolfe_c1: float = 1e-4,
        wolfe_c2: float = 0.9,
    ) -> None:
        self._impl = None  # IKSolver.__getattr__ forwards to it
        sampler = sampler_of(sampler, "IKSolverNative")
        lm = {"lambda_initial": lambda_initial, "lambda_factor": lambda_factor, "lambda_min": lambda_min, "lambda_max": lambda_max,
              "rho_min": rho_min}
        lbfgs = {"history_len": history_len, "h0_scale": h0_scale, "line_search_alphas": line_search_alphas, "wolfe_c1": wolfe_c1,
                 "wolfe_c2": wolfe_c2}
        if sampler != PROTOCOL:
            super().__init__(model, n_problems, objectives, optimizer=optimizer, jacobian_mode=jacobian_mode, sampler=sampler,
                             n_seeds=n_seeds, noise_std=noise_std, rng_seed=rng_seed, joint_dof_mask=joint_dof_mask, **lm, **lbfgs)
            return
        # IKSolver.__init__ with the protocol sampler (Newton 1.8.0's checks, then its construction)
        if isinstance(optimizer, str):
            optimizer = IKOptimizer(optimizer)
        if isinstance(jacobian_mode, str):
            jacobian_mode = IKJacobianType(jacobian_mode)
        if n_seeds < 1:
            raise ValueError("n_seeds must be >= 1")
        if joint_dof_mask is not None and optimizer is not IKOptimizer.LM:
            raise ValueError("joint_dof_mask is only supported by the LM optimizer")
        mask = check_joint_dof_mask(model, joint_dof_mask, "IKSolverNative")  # the sampler keeps the held dofs
        self._init_frontend(model, n_problems, objectives, optimizer, PROTOCOL, n_seeds, noise_std, rng_seed)
        self._init_holding(held_dofs(model, (), mask))
        if optimizer is IKOptimizer.LM:
            self._impl = IKOptimizerLM(model, self.n_expanded, objectives, problem_idx=self.problem_idx_expanded,
                                       jacobian_mode=jacobian_mode, joint_dof_mask=joint_dof_mask, **lm)
        elif optimizer is IKOptimizer.LBFGS:
            self._impl = IKOptimizerLBFGS(model, self.n_expanded, objectives, problem_idx=self.problem_idx_expanded,
                                          jacobian_mode=jacobian_mode, **lbfgs)
        else:
            raise ValueError(f"Unsupported optimizer: {optimizer}")
        self.costs_expanded = self._impl.costs


@dataclass
class IKResult:
    """A multi-seed solve: ``joint_q`` ``(n_problems, n_coords)``, best ``costs`` ``(n_problems,)`` (numpy), and the solver."""

    joint_q: np.ndarray
    costs: np.ndarray
    solver: IKSolver


def solve(model, links, positions, rotations=None, *, solver: str = "branch", joint_q=None, iterations: int = 24,
          offsets=None, rotation_offsets=None, position_weight: float = 1.0, rotation_weight: float = 1.0,
          limit_weight: float | None = 10.0, posture_weights=None, rest_pose=None, extra_objectives=(), **kwargs) -> IKResult:
    """IK of ``n`` problems from target arrays, by the paper's protocol unless told otherwise: the
    objectives of ``make_objectives`` (targets, limits, optional posture), the solver picked by name from
    ``newton_branch.registry`` (``"branch"``, ``"native"``, ...) and built with ``IKSolver``'s vocabulary,
    then one ``step(joint_q, out, iterations=iterations)``.

    Args:
        joint_q: Input pose per problem ``(n, n_coords)`` or ``(n_coords,)`` (default ``model.joint_q``).
        iterations: LM iterations per seed (``step``'s).
        posture_weights, rest_pose: An ``IKObjectivePosture`` (see ``make_objectives``).
        extra_objectives: More objectives after those (``BranchObjective``s: user-defined, collision),
            with per-problem values sized ``n``.
        **kwargs: ``IKSolver`` keywords and solver-specific ones, passed to the factory; defaults
            ``n_seeds=17``, ``sampler="protocol"``, ``jacobian_mode="analytic"``.
    """
    from newton_branch import registry

    objectives = make_objectives(model, links, positions, rotations, offsets=offsets, rotation_offsets=rotation_offsets,
                                 position_weight=position_weight, rotation_weight=rotation_weight, limit_weight=limit_weight,
                                 posture_weights=posture_weights, rest_pose=rest_pose) + list(extra_objectives)
    n = np.asarray(positions).shape[0]
    q0 = model.joint_q.numpy() if joint_q is None else np.asarray(joint_q, np.float32)
    q0 = np.ascontiguousarray(np.broadcast_to(q0, (n, model.joint_coord_count)), dtype=np.float32)
    kwargs = {"n_seeds": 17, "sampler": PROTOCOL, "jacobian_mode": "analytic", **kwargs}
    ik_solver = registry.get("ik", solver)(model, n, objectives, **kwargs)
    q_in = wp.array(q0, dtype=wp.float32, device=model.device)
    q_out = wp.zeros_like(q_in)
    ik_solver.step(q_in, q_out, iterations=iterations)
    return IKResult(q_out.numpy().copy(), best_costs(ik_solver), ik_solver)
