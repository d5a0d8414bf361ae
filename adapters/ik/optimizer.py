"""``IKOptimizerBranch``: Newton's Levenberg-Marquardt optimizer with BRANCH's residuals, Jacobian step and
linear solve (paper Sec. IV-a).

A ``newton.ik.IKOptimizerLM`` with its exact signature: it overrides residual evaluation, the Jacobian step
and the linear solve and inherits the rest (the damping schedule on ``lambda_values``, step integration,
``step``, ``reset``, ``compute_costs``). Its problem is stated with the library's public API from the
objectives: ``@br.residual`` terms (``residuals``: Newton's definitions and weights) on Newton's FK poses
and motion subspaces, ``br.damping`` on ``lambda_values`` by reference. Every ``jacobian_mode`` gives the
same iterates, kinematics are refreshed before every linearization and held dofs leave the solve:
docs/decisions.md ("The IK optimizer") says why, and what differs from native.

Conventions: Newton's. Quaternions ``(x, y, z, w)``; positions [m]; rotations [rad]; ``joint_q`` is
``(rows, joint_coord_count)``; steps, masks and motion subspaces per dof (``joint_dof_count``). Nothing
allocates or synchronizes after construction: a whole solve captures with ``wp.ScopedCapture``.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import ClassVar

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.newton_ik._newton import (
    IKJacobianType,
    IKOptimizerLM,
    enum_of,
    initialize_body_q,
    row_costs,
    specialized_instance,
)
from newton_branch.newton_ik.model import dof_coordinates
from newton_branch.newton_ik.objective import ResidualLaunch, Value, group_terms, warp_dtype
from newton_branch.newton_ik.objectives import as_branch_objective
from newton_branch.runtime import background
from newton_branch.runtime.background import Build
from newton_branch.runtime.staged import Staged
from newton_branch.tuning import configs
from newton_branch.tuning import ik as policy
from newton_branch.tuning.choose import Asked
from newton_branch.tuning.compile_bound import quick_configuration, slow_to_compile
from newton_branch.tuning.configs import AUTO, Configuration
from newton_branch.tuning.costmodel import shipped

from ..staging import BackgroundCompiled
from . import kernels
from .setup import IKSetup

JACOBIAN_MODES = tuple(m.value for m in IKJacobianType)  # "autodiff", "analytic", "mixed"


def jacobian_mode_of(mode, who: str) -> IKJacobianType:
    """``mode`` (an ``IKJacobianType`` or its value) as an ``IKJacobianType``; a ``ValueError`` names the values."""
    return enum_of(IKJacobianType, mode, who, "jacobian_mode")


FINISH_TILED_MAX_ROWS = 8192  # above this, one thread per row is faster (docs/decisions.md)


class NoDenseJacobianError(AttributeError):
    """Raised on reading ``IKOptimizerBranch.jacobian``: the adapter forms no dense Jacobian."""


NO_DENSE_JACOBIAN = (
    "IKOptimizerBranch forms no dense Jacobian: its generated kernels linearize every residual term (exact "
    "analytic rows) straight into the structured factorization of J^T J + lambda I, so there is no "
    "(n_batch, n_residuals, joint_dof_count) array to read. For the Jacobian itself, build "
    "newton.ik.IKOptimizerLM with the same arguments; for the solve's inputs, read residuals, costs, "
    "body_q and joint_S_s."
)


class IKOptimizerBranch(BackgroundCompiled, IKOptimizerLM):
    """``IKOptimizerLM`` whose residual evaluation, Jacobian step and linear solve are BRANCH's.

    Takes ``IKOptimizerLM``'s parameters (positional order, defaults), then ``locked_joints``, ``order``, ``schedule``,
    ``schedule_options``, ``specialize``, ``tuning_cache``, ``compile``. Every ``jacobian_mode`` gives the same iterates.
    ``objectives`` may be an ``IKSetup``. ``joint_dof_mask`` (``True`` = optimized), ``locked_joints``: held dofs. ``order``,
    ``schedule``: ``"tree"``, ``"dense"``, a ``br.Schedule`` kind or ``"auto"`` (``tuning.ik``).
    ``compile``: ``"background"`` (default; ``runtime.staged``: solve at once on a configuration ready in seconds,
    switch at the first ``step`` after the chosen one compiled in another process) or ``"wait"`` (compile it now).

    Raises:
        ValueError, TypeError: Before any launch, naming the item (``IKSetup.build``; order, schedule, mode, compile).
    Attributes:
        problem, plan, solver, u, x: BRANCH's; order, schedule_kind, specialize: what runs now; configuration: how it
            was chosen; pending: the configuration compiling, or ``None``; setup: the ``IKSetup``; jacobian: raises.
    """

    _branch_cache: ClassVar[dict] = {}

    def __new__(cls, model, n_batch, objectives, *args, **kwargs):
        return specialized_instance(cls, model, n_batch, objectives, IKOptimizerBranch._branch_cache)

    def __init__(
        self,
        model,
        n_batch: int,
        objectives,
        lambda_initial: float = 0.1,
        jacobian_mode: IKJacobianType | str = IKJacobianType.AUTODIFF,
        lambda_factor: float = 2.0,
        lambda_min: float = 1e-5,
        lambda_max: float = 1e10,
        rho_min: float = 1e-3,
        *,
        problem_idx=None,
        joint_dof_mask=None,
        locked_joints=None,
        order: str | None = AUTO,
        schedule: str | None = AUTO,
        schedule_options: dict | None = None,
        specialize: bool | None = None,
        tuning_cache=None,
        compile: str = "background",  # noqa: A002 - the issue's keyword
    ):
        jacobian_mode = jacobian_mode_of(jacobian_mode, "IKOptimizerBranch")
        mode = background.mode_of(compile, "IKOptimizerBranch")
        if isinstance(objectives, IKSetup):  # checked once by the caller (IKSolverBranch): its mask and locked joints count
            if objectives.model is not model or joint_dof_mask is not None or locked_joints is not None:
                raise ValueError("IKOptimizerBranch: an IKSetup carries its model, joint_dof_mask and locked_joints; pass none beside it")
            setup = objectives
        else:
            setup = IKSetup.build(model, objectives, joint_dof_mask, locked_joints, "IKOptimizerBranch")
        objectives, joint_dof_mask = list(setup.objectives), setup.joint_dof_mask
        full, robot, red_to_full = setup.full, setup.robot, setup.solved_dofs
        self.setup = setup
        self.locked_bodies, self.solved_dofs = setup.locked_bodies, red_to_full
        asked = policy.check(Asked(order=AUTO if order is None else order, schedule=AUTO if schedule is None else schedule,
                                   specialize=specialize, block_dim=(schedule_options or {}).get("block_dim"), cache=tuning_cache))
        self._jacobian_placeholder = None  # what Newton's _ctx_solver hands on as ctx.jacobian_out
        # Newton's construction in analytic mode (no autodiff buffers or tape: the adapter's rows are
        # exact in every mode); then the mode asked for is what ``jacobian_mode`` reads.
        super().__init__(model, n_batch, objectives, lambda_initial, IKJacobianType.ANALYTIC, lambda_factor,
                         lambda_min, lambda_max, rho_min, problem_idx=problem_idx, joint_dof_mask=joint_dof_mask)
        self.jacobian_mode = jacobian_mode
        self._iteration = 0  # of the LM iteration running (_step), for the kinematics refresh
        self._build(full, robot, red_to_full, schedule_options or {}, asked, mode)

    # -- Newton's dense-Jacobian seams -------------------------------------------------------------
    @property
    def jacobian(self):
        """Not formed: raises ``NoDenseJacobianError`` (see ``NO_DENSE_JACOBIAN``)."""
        raise NoDenseJacobianError(NO_DENSE_JACOBIAN)

    def _alloc_solver_buffers(self, grad: bool) -> None:
        """``IKOptimizerLM._alloc_solver_buffers`` (Newton 1.8.0) in analytic mode, without the dense
        ``(n_batch, n_residuals, joint_dof_count)`` Jacobian: the same buffers, names and shapes."""
        del grad  # no autodiff buffers: the adapter's rows are exact in every mode
        dev, model, B = self.device, self.model, self.n_batch
        self.qd_zero = wp.zeros((B, self.n_dofs), dtype=wp.float32, device=dev)
        self.body_q = wp.empty((B, model.body_count), dtype=wp.transform, device=dev)
        wp.launch(initialize_body_q, dim=self.body_q.shape, inputs=[model.body_q], outputs=[self.body_q], device=dev)
        self.body_qd = None
        self.residuals = wp.zeros((B, self.n_residuals), dtype=wp.float32, device=dev)
        self.residuals_proposed = wp.zeros((B, self.n_residuals), dtype=wp.float32, device=dev)
        self.residuals_3d = wp.zeros((B, self.n_residuals, 1), dtype=wp.float32, device=dev)
        self._jacobian_placeholder = wp.zeros((1, 1, 1), dtype=wp.float32, device=dev)
        self.dq_dof = wp.zeros((B, self.n_dofs), dtype=wp.float32, device=dev)
        self.joint_q_proposed = wp.zeros((B, self.n_coords), dtype=wp.float32, device=dev)
        self.costs = wp.zeros(B, dtype=wp.float32, device=dev)
        self.costs_proposed = wp.zeros(B, dtype=wp.float32, device=dev)
        self.lambda_values = wp.zeros(B, dtype=wp.float32, device=dev)
        self.accept_flags = wp.zeros(B, dtype=wp.int32, device=dev)
        self.pred_reduction = wp.zeros(B, dtype=wp.float32, device=dev)
        self.problem_idx_identity = wp.array(np.arange(B, dtype=np.int32), dtype=wp.int32, device=dev)
        self.X_local = wp.zeros((B, model.joint_count), dtype=wp.transform, device=dev)
        self.joint_S_s = wp.zeros((B, self.n_dofs), dtype=wp.spatial_vector, device=dev)

    def _ctx_solver(self, joint_q, *, residuals=None, jacobian=None):
        """``IKOptimizerLM._ctx_solver``; its ``jacobian_out`` is a placeholder (never written or read)."""
        return super()._ctx_solver(joint_q, residuals=residuals, jacobian=self._jacobian_placeholder if jacobian is None else jacobian)

    def _validate_ctx_for_mode(self, ctx) -> None:
        """The context the adapter reads, whatever ``jacobian_mode`` says (no autodiff buffers exist)."""
        missing = [name for name in ("joint_q", "residuals", "fk_body_q", "problem_idx", "motion_subspace", "fk_X_local")
                   if getattr(ctx, name) is None]
        if missing:
            raise RuntimeError(f"solver context missing: {', '.join(missing)}")

    def _no_dense_jacobian(self, *args, **kwargs):
        raise NoDenseJacobianError(NO_DENSE_JACOBIAN)

    _jacobian_autodiff = _jacobian_analytic = _apply_joint_dof_mask = _no_dense_jacobian

    # -- construction ------------------------------------------------------------------------------
    def _build(self, full: br.Articulation, robot: br.Articulation, red_to_full: np.ndarray, schedule_options: dict, asked: Asked,
               mode: str):
        dev, B = self.device, self.n_batch
        n_red = robot.n_dofs
        full_to_red = np.full(full.n_dofs, -1, np.int32)
        full_to_red[red_to_full] = np.arange(n_red, dtype=np.int32)
        dof_coord = dof_coordinates(self.model)
        self._full_to_red = wp.array(full_to_red, dtype=wp.int32, device=dev)
        self._dof_coord = wp.array(dof_coord, dtype=wp.int32, device=dev)
        self._q_red = wp.zeros((B, n_red), dtype=wp.float32, device=dev)
        self._S_red = wp.zeros((B, n_red), dtype=wp.spatial_vector, device=dev)
        self._body_q_proposed = wp.zeros_like(self.body_q)  # FK of the proposed step (_residuals_analytic)
        self._qd_zero_in = wp.zeros((B, self.n_dofs), dtype=wp.float32, device=dev)  # the integration's zero velocities: never written
        self._qd_scratch = wp.zeros((B, self.n_dofs), dtype=wp.float32, device=dev)  # the velocities it writes: never read

        u = br.tangents(robot, instances=B, q=self._q_red)
        x = br.twists(u, pose=self.body_q, S=self._S_red)
        prob = br.Problem()
        # Every objective as a BranchObjective, its items grouped into terms (one per residual where the
        # samples are distinct, as position objectives on distinct links); values read by reference are
        # gathered per row into one (B, E) buffer per term and value at every solve.
        bound = [(as_branch_objective(o, self.model).bind(self.model), self.residual_offsets[k]) for k, o in enumerate(self.objectives)]
        terms = group_terms(bound, full_to_red >= 0)
        problem_rows = self.problem_idx.numpy()
        self._gathers, buffers = [], {}
        for ti, t in enumerate(terms):
            bindings = {}
            for n in t.residual.samples if t.solved else ():
                el = t.elements(n)
                bindings[n] = x[el.tolist()] if dict(t.kinds)[n] == "twist" else u.dofs[full_to_red[el].tolist()]
            for n in t.residual.values:
                const = t.constant(n)
                bindings[n] = const if const is not None else self._value_buffer(t, n, problem_rows)
                if const is None:
                    buffers[(ti, n)] = bindings[n]
            if t.solved:
                prob.add(t.residual, weight=t.weights(), name=f"{t.parts[0][0].label}#{ti}", **bindings)
        prob.add(br.damping(u, weight=br.per_instance(self.lambda_values)), name="damping")
        self._residual_launch = ResidualLaunch(self.model, terms, dev, values=buffers) if terms else None
        covered = {int(r) + a for t in terms for r in t.rows() for a in range(t.residual.rows)}
        self._zero_residuals = len(covered) < self.n_residuals  # rows no item writes (unlimited, unweighted dofs)
        self.terms = terms
        self.problem, self.u, self.x = prob, u, x
        plan_of = policy.plans(prob)  # the problem's plan per order, planned once for the choice and the build
        # what compile="wait" compiles, and how it was chosen
        config, self._chosen = policy.choose_configuration(prob, B, dev, dataclasses.replace(asked, plan_of=plan_of))
        final = Build(config.name, plan_of(config.order), config.schedule, {**config.schedule_options(), **schedule_options}, config.specialize)
        quick = functools.partial(self._quick, config, plan_of, asked.order, robot.n_dofs)
        self._stage(Staged("IKOptimizerBranch", prob, dev, final, mode, quick))

    def _quick(self, final: Configuration, plan_of, order: str, n_dofs: int, cached) -> tuple[Build | None, str]:
        """The configuration to solve on while ``final`` compiles (``compile_bound.quick_configuration``): the IK
        candidates of ``order`` (every order for ``"auto"``) that the compile bound's rules keep, the cost model's
        fastest first (the rules' exclusions would take a minute to compile: not worth asking the cache about)."""
        cuda = self.device.is_cuda
        pool = [c for c in policy.candidates(cuda) if (order == AUTO or c.order == order) and not slow_to_compile(c, n_dofs, cuda)]
        ranked = [c for c, _ in shipped().rank(pool, self.n_batch, n_dofs, cuda=cuda)]

        def build(c: Configuration) -> Build:
            return Build(c.name, plan_of(c.order), c.schedule, c.schedule_options(), c.specialize)

        chosen, why = quick_configuration(final, ranked, plan_of, lambda c: cached(build(c)), cuda)
        return (None if chosen is None else build(chosen)), why

    def _adopt(self) -> None:
        """Take the solver in use (``self._staged``) and its configuration's attributes."""
        self.solver = self._staged.solver
        self.plan = self.solver.plan
        config = configs.parse(self._staged.configuration)
        self.order, self.schedule_kind, self.specialize = config.order, config.schedule, config.specialize

    def report(self) -> dict:
        """The compiled solver's report (``br.Solver.report``) with ``configuration`` (which runs and why) and
        ``compile`` (``Staged.report``: first, final, pending, state, why, background_compile_s, error)."""
        return {**self.solver.report(), "configuration": self.configuration, "compile": self._staged.report()}

    def _value_buffer(self, term, name: str, problem_rows: np.ndarray) -> wp.array:
        """A term's value as a per-row buffer ``(B, E)``: constants written now, arrays read by reference
        gathered at every solve (``_gather_objective_values``)."""
        dtype = warp_dtype(term.residual.annotation(name))
        parts, first = [], 0
        host_rows = None
        for items, ix, _ in term.parts:
            v = items.values[name]
            if v.const is not None:
                host_rows = host_rows if host_rows is not None else np.zeros((self.n_batch, term.E) + v.const.shape[2:], np.float32)
                host_rows[:, first : first + len(ix)] = v.const[np.minimum(problem_rows, v.const.shape[0] - 1)][:, np.minimum(ix, v.const.shape[1] - 1)]
            else:
                parts.append((v, ix, first))
            first += len(ix)
        words = Value(term.residual.annotation(name)).words
        if host_rows is None:
            buf = wp.zeros((self.n_batch, term.E), dtype=dtype, device=self.device)
        else:
            buf = wp.array(host_rows.astype(np.float32), dtype=dtype, device=self.device)
        dst = wp.array(ptr=buf.ptr, dtype=wp.float32, shape=(self.n_batch, term.E * words), device=self.device, copy=False)
        for v, ix, first in parts:
            self._gathers.append((v.words_view(), wp.array(ix, dtype=wp.int32, device=self.device), words, first, dst, buf, v.source))
        return buf

    # -- overrides ---------------------------------------------------------------------------------
    def step(self, joint_q_in, joint_q_out, iterations: int = 10, step_size: float = 1.0) -> None:
        """``IKOptimizerLM.step``, after the switch to the chosen configuration where its background compile has
        landed (``Staged.poll``: never inside a graph capture) and gathering the objectives' current targets per row."""
        self._staged.poll()
        self._gather_objective_values()
        super().step(joint_q_in, joint_q_out, iterations=iterations, step_size=step_size)

    def _compute_residuals(self, joint_q, output_residuals=None):
        """``IKOptimizerLM._compute_residuals`` (behind ``compute_costs``), after gathering the objectives'
        current targets per row."""
        self._gather_objective_values()
        return super()._compute_residuals(joint_q, output_residuals)

    def _step(self, joint_q, step_size: float = 1.0, iteration: int = 0) -> None:
        """One LM iteration: ``IKOptimizerLM._step``'s sequence (Newton 1.8.0) with the same results, bit
        for bit, in fewer launches (the graph of a solve is a chain of short kernels at small batches):

        * the current cost is computed at iteration 0 only: afterwards ``costs`` already holds the cost
          of ``residuals`` (``_update_lm_state`` copies the proposed cost on accept, keeps it on reject),
          which native's launch recomputes from the same values with the same loop;
        * no ``residuals_3d`` copy and no ``dq_dof.zero_()``: native's dense solve reads the first, and
          ``_solve_tiled`` here writes every entry of ``dq_dof`` (exact zeros on held dofs);
        * the step's finish and the integration of the proposal in one launch at up to
          ``FINISH_TILED_MAX_ROWS`` rows (``kernels.finish_integrate_tiled``), and no zeroing of the
          velocities Newton's integration writes (they go to a scratch buffer; the zero input stays zero);
        * the proposed cost, the ratio test and the update in one launch (``kernels.cost_accept_update``).

        Remembers the iteration for the kinematics refresh of ``_jacobian_at``."""
        self._iteration = iteration
        ctx = self._ctx_solver(joint_q)
        if iteration == 0:
            self._residuals_analytic(ctx)
            wp.launch(row_costs, dim=self.n_batch, inputs=[ctx.residuals, self.n_residuals], outputs=[self.costs], device=self.device)
        self._jacobian_at(ctx)
        self._solve_and_integrate(joint_q, step_size)
        self._residuals_analytic(self._ctx_solver(self.joint_q_proposed, residuals=self.residuals_proposed))
        wp.launch(kernels.cost_accept_update, dim=self.n_batch, device=self.device,
                  inputs=[self.joint_q_proposed, self.residuals_proposed, self.pred_reduction, self.rho_min, self.n_coords, self.n_residuals,
                          self.lambda_factor, self.lambda_min, self.lambda_max],
                  outputs=[joint_q, self.residuals, self.costs, self.costs_proposed, self.accept_flags, self.lambda_values])

    def _residuals_analytic(self, ctx) -> None:
        """Newton's FK, then every residual of Newton's vector in one launch from the objectives'
        residuals (``ResidualLaunch``). The proposed step's poses go to their own buffer, so the current
        poses stay valid for rows that reject it (``_jacobian_at``)."""
        proposed = ctx.residuals.ptr == self.residuals_proposed.ptr
        body_q = self._body_q_proposed if proposed else self.body_q
        self._forward_kinematics(ctx.joint_q, body_q, ctx.fk_X_local)
        if self._zero_residuals and ctx.residuals.ptr not in (self.residuals.ptr, self.residuals_proposed.ptr):
            ctx.residuals.zero_()  # the optimizer's own buffers were allocated zero, and no launch writes those rows
        if self._residual_launch is not None:
            self._residual_launch.evaluate(body_q, ctx.joint_q, ctx.residuals, self.problem_idx_identity)

    def _forward_kinematics(self, joint_q, body_q, X_local) -> None:
        """Newton's ``_fk_two_pass`` of ``joint_q`` into ``body_q`` (``X_local`` its workspace): in one launch
        (``kernels.fk_one_pass``, the same poses) up to ``FINISH_TILED_MAX_ROWS`` rows, else Newton's two."""
        m, rows = self.model, joint_q.shape[0]
        if rows > FINISH_TILED_MAX_ROWS:
            self._fk_two_pass(m, joint_q, body_q, X_local, rows)
            return
        wp.launch(kernels.fk_one_pass, dim=(rows, m.joint_count), device=self.device,
                  inputs=[m.joint_type, m.joint_articulation, joint_q, m.joint_q_start, m.joint_qd_start, m.joint_axis, m.joint_dof_dim,
                          m.joint_X_p, m.joint_X_c, m.joint_parent, m.joint_child, m.joint_ancestor],
                  outputs=[X_local, body_q])

    def _residuals_autodiff(self, ctx) -> None:
        """What ``IKOptimizerLM`` calls in autodiff and mixed mode: the same evaluation, no tape
        (``_residuals_analytic``; the adapter's rows are exact in every mode)."""
        self._residuals_analytic(ctx)

    def _jacobian_at(self, ctx):
        """Refresh the kinematics at ``ctx.joint_q`` (poses, motion subspaces, dof coordinates; one launch)
        and linearize every term into the solver's slots; the dense Jacobian is never formed.

        Iteration 0 follows the residual evaluation at ``ctx.joint_q``, so ``body_q`` is current; later
        iterations take each row's poses from the proposed step's FK where that step was accepted."""
        m = self.model
        select = 0 if self._iteration == 0 else 1
        wp.launch(kernels.refresh_kinematics, dim=(ctx.joint_q.shape[0], m.joint_count), device=self.device,
                  inputs=[select, self.accept_flags, self._body_q_proposed, m.joint_type, m.joint_parent, m.joint_child,
                          m.joint_q_start, m.joint_qd_start, m.joint_axis, m.joint_dof_dim, m.joint_X_p, ctx.joint_q,
                          self._full_to_red, self._dof_coord],
                  outputs=[self.body_q, self.joint_S_s, self._q_red, self._S_red])
        self.solver.linearize()
        return ctx.jacobian_out

    def _step_words(self):
        """Factor and solve the damped step (``solver.step()``); ``(work, dof_word, y_word)``: the workspace, the
        words of the step's dofs and of the forward-substitution vector ``y`` (the predicted reduction's)."""
        step = self.solver.step()
        work, dof_word = step.dof_words(self.u)
        _, y_word = step.decrement_words()
        return work, dof_word, y_word

    def _solve_tiled(self, jacobian, residuals, lambda_values, dq_dof, pred_reduction) -> None:
        """The damped step ``dz = -(J^T J + lambda I)^-1 J^T r`` from the compiled (plan, schedule), scattered
        from the solver's workspace into ``dq_dof``, and native's predicted reduction into ``pred_reduction``."""
        work, dof_word, y_word = self._step_words()
        args = {"device": self.device, "inputs": [work, dof_word, y_word, self._full_to_red, lambda_values], "outputs": [dq_dof, pred_reduction]}
        if self.n_batch <= FINISH_TILED_MAX_ROWS:
            wp.launch_tiled(kernels.finish_step_tiled, dim=[self.n_batch], block_dim=kernels.FINISH_LANES, **args)
        else:
            wp.launch(kernels.finish_step, dim=self.n_batch, **args)

    def _solve_and_integrate(self, joint_q, step_size: float) -> None:
        """``_solve_tiled`` (the damped step into ``dq_dof``, native's predicted reduction), then Newton's
        ``_integrate_dq`` of ``joint_q + dq_dof`` into ``joint_q_proposed``: one launch at up to
        ``FINISH_TILED_MAX_ROWS`` rows, else one thread per row and Newton's kernel a thread per (row, joint)."""
        if self.n_batch > FINISH_TILED_MAX_ROWS:
            self._solve_tiled(None, self.residuals_3d, self.lambda_values, self.dq_dof, self.pred_reduction)
            m = self.model
            wp.launch(self._integrate_dq_dof, dim=[self.n_batch, m.joint_count], device=self.device,
                      inputs=[m.joint_type, m.joint_parent, m.joint_child, m.joint_q_start, m.joint_qd_start, m.joint_dof_dim,
                              m.joint_X_c, m.body_com, joint_q, self.dq_dof, self._qd_zero_in, step_size],
                      outputs=[self.joint_q_proposed, self._qd_scratch])
            return
        m = self.model
        work, dof_word, y_word = self._step_words()
        wp.launch_tiled(kernels.finish_integrate_tiled, dim=[self.n_batch], block_dim=kernels.FINISH_LANES, device=self.device,
                        inputs=[work, dof_word, y_word, self._full_to_red, self.lambda_values, m.joint_type, m.joint_parent,
                                m.joint_child, m.joint_q_start, m.joint_qd_start, m.joint_dof_dim, m.joint_X_c, m.body_com,
                                joint_q, self._qd_zero_in, step_size],
                        outputs=[self.dq_dof, self.pred_reduction, self.joint_q_proposed, self._qd_scratch])

    def _gather_objective_values(self) -> None:
        """The objectives' current values read by reference (targets, rest poses) into the per-row
        buffers the residual evaluation and the solver's terms read."""
        for src, items, words, first, dst, _, _ in self._gathers:
            wp.launch(kernels.gather_words, dim=(self.n_batch, items.shape[0] * words), device=self.device,
                      inputs=[src, self.problem_idx, items, words, first], outputs=[dst])
