"""``TrajectoryIKBranch``: ``TrajectoryIKDense`` whose factor-and-substitute step is a generated
BRANCH solver on the frames plan (paper Sec. IV-b).

Only ``_solve_banded`` changes. The assembled superblocks are BRANCH's problem, bound by reference and
allocated once: free frame blocks ``o = br.blocks(m, instances=P, frames=S)``, ``br.quadratic`` on each
diagonal superblock ``d_bar`` and ``br.coupling`` on the off-diagonal ones ``l_bar``; the plan is
``br.order.frames(o, time=...)`` (chronological or cyclic elimination of the frames), compiled dofs-only
(``resolve=False``); each iteration runs ``factor()`` and ``solve(rhs=b_bar, on=o)`` (``z = -H^-1 b``)
read with ``Step.blocks`` into ``x_bar``. Where a front exceeds the shared-memory budget the compiler
splits its factor (the G1's and H1's cyclic fronts).
"""

from __future__ import annotations

import functools

import newton_branch as br
from newton_branch.baselines.trajectory.dense import DEFAULT_ITERATIONS, TrajectoryIKDense
from newton_branch.runtime import background
from newton_branch.runtime.background import Build
from newton_branch.runtime.staged import Staged
from newton_branch.tuning import configs
from newton_branch.tuning import trajectory as policy
from newton_branch.tuning.choose import Asked
from newton_branch.tuning.compile_bound import quick_configuration
from newton_branch.tuning.configs import AUTO

from ..staging import BackgroundCompiled


class TrajectoryIKBranch(BackgroundCompiled, TrajectoryIKDense):
    """``TrajectoryIKDense`` with a generated BRANCH factor-and-substitute on the frames plan.

    ``TrajectoryIKDense``'s signature, then ``time``, ``schedule``, ``schedule_options``, ``specialize``, ``tuning_cache``,
    ``compile`` (``IKOptimizerBranch``'s; ``pending``, ``wait_compiled``, ``on_switch``: ``adapters.staging``).

    Args:
        time: ``"chrono"`` (frame by frame), ``"cyclic"`` (cyclic reduction: depth ``log2 S``) or ``"auto"``.
        schedule: A ``br.Schedule`` kind or ``"auto"`` (either ``"auto"``: ``tuning.trajectory.choose_configuration``).
        schedule_options: The ``br.Schedule`` constructor's keywords (fused, cooperative: ``block_dim``).
        specialize: Plan-specialised kernels (``br.compile(..., specialize=True)``).
        tuning_cache: The cache ``"auto"`` reads (a path, a ``TuningCache``, or ``None``: the default file).
    Attributes:
        time, schedule_kind: The configuration that runs; configuration: how it was chosen (``source``: given,
            tuned or rule; ``why``; ``configuration``: its name); blocks, problem, plan, solver: BRANCH's.
    """

    def __init__(self, model, n_frames: int, objectives, n_problems: int = 1, *, fixed_frames=(0,), frame_counts=None,
                 lambda_initial: float = 0.1, lambda_factor: float = 2.0, lambda_min: float = 1e-5, lambda_max: float = 1e10,
                 rho_min: float = 1e-3, memory_budget: int | None = None, time: str = AUTO, schedule: str = AUTO,
                 schedule_options: dict | None = None, specialize: bool = False, tuning_cache=None,
                 compile: str = "background"):  # noqa: A002 - the IK adapter's keyword
        who = type(self).__mro__[1].__name__
        self._mode = background.mode_of(compile, who)
        self._asked = policy.check(Asked(time=time, schedule=schedule, cache=tuning_cache, frames=n_frames), who)
        if schedule_options is not None and not isinstance(schedule_options, dict):
            raise ValueError(f"{who}: schedule_options must be a dict of br.Schedule keywords, got {type(schedule_options).__name__}")
        self._schedule_options, self.specialize = dict(schedule_options or {}), bool(specialize)
        super().__init__(model, n_frames, objectives, n_problems, fixed_frames=fixed_frames, frame_counts=frame_counts,
                         lambda_initial=lambda_initial, lambda_factor=lambda_factor, lambda_min=lambda_min, lambda_max=lambda_max,
                         rho_min=rho_min, memory_budget=memory_budget)

    def _extra_storage_bytes(self) -> int:
        """BRANCH's workspace is checked by ``br.compile`` against the device's free memory (plan report)."""
        return 0

    def _init_linear_solver(self) -> None:
        P, S, m = self.n_problems, self.n_super, self.block_width
        o = br.blocks(m, instances=P, frames=S, name="frames")
        prob = br.Problem()
        prob.add(br.quadratic(o, self.d_bar), name="diagonal")
        if S > 1:
            prob.add(br.coupling(o[:, 1:], o[:, :-1], self.l_bar), name="neighbours")
        self.blocks, self.problem = o, prob
        config, self._chosen = policy.choose_configuration(prob, P, self.device, self._asked)
        if config.block_dim is not None and not self._schedule_options:
            self._schedule_options = config.schedule_options()
        plan = br.plan(prob, br.order.frames(o, time=config.time))
        name = configs.Configuration(configs.FRAMES, config.schedule, self.specialize, self._schedule_options.get("block_dim"), time=config.time).name
        final = Build(name, plan, config.schedule, self._schedule_options, self.specialize, {"resolve": False})
        self._stage(Staged(type(self).__mro__[1].__name__, prob, self.device, final, self._mode, functools.partial(self._quick, final)))
        self._rhs = self.b_bar.flatten()
        self._x_blocks = self.x_bar.reshape((P, S, 1, m))

    def _quick(self, final: Build, cached) -> tuple[Build | None, str]:
        """The configuration to solve on while ``final`` compiles (``compile_bound.quick_configuration``): the
        search space's tile schedules where cached, else the table-driven levels schedule on the same plan."""
        cuda, plan = self.device.is_cuda, final.plan
        pool = [c for c in policy.search_space(cuda) if c.time == configs.parse(final.name, times=True).time]
        pool.append(configs.Configuration(configs.FRAMES, "levels", time=pool[0].time))

        def build(c):
            return Build(c.name, plan, c.schedule, c.schedule_options(), c.specialize, {"resolve": False})

        chosen, why = quick_configuration(configs.parse(final.name, times=True), pool, lambda order: plan, lambda c: cached(build(c)), cuda)
        return (None if chosen is None else build(chosen)), why

    def _adopt(self) -> None:
        """Take the solver in use (``self._staged``) and its configuration's attributes."""
        self.solver = self._staged.solver
        self.plan = self.solver.plan
        config = configs.parse(self._staged.configuration, times=True)
        self.time, self.schedule_kind, self.specialize = config.time, config.schedule, config.specialize

    def step(self, joint_q_in, joint_q_out, iterations: int = DEFAULT_ITERATIONS, step_size: float = 1.0) -> None:
        """``TrajectoryIKDense.step``, after the switch to the chosen configuration where its background compile
        has landed (``Staged.poll``: never inside a graph capture)."""
        self._staged.poll()
        super().step(joint_q_in, joint_q_out, iterations=iterations, step_size=step_size)

    def _solve_banded(self) -> None:
        """``x_bar = -H^-1 b_bar`` by the generated solver: factor and solve on the frame blocks in one pass
        over the fronts (``solve(..., factor=True)``)."""
        self.solver.solve(rhs=self._rhs, on=self.blocks, factor=True).blocks(self.blocks, out=self._x_blocks)

    def report(self) -> dict:
        """The plan report of the BRANCH solver, with the configuration and ``kb``."""
        out = dict(self.solver.report())
        out.update(time=self.time, schedule=self.schedule_kind, specialize=self.specialize, kb=self.kb, block_width=self.block_width,
                   configuration=self.configuration, compile=self._staged.report())
        return out
