"""The trajectory policy: what ``TrajectoryIKBranch``'s ``time="auto"`` / ``schedule="auto"`` may pick, and how.

* What may be asked (``check``): ``time`` (``TIMES``), ``schedule`` (``SCHEDULES``) and the tuning ``cache``;
  ``frames``, the horizon ``T`` the cache cell is keyed by, comes with them (the problem holds superblocks
  of frames, not ``T``).
* The candidates: ``search_space`` (chrono and cyclic x fused and cooperative, on CUDA at each of
  ``BLOCK_DIMS``), ``candidates`` by name, spelled and read by ``configuration_name`` / ``parse_configuration``.
* The rule without a tuned cell (the cost model is fitted to single-frame IK and is not asked):
  ``auto_configuration``, the paper's trajectory map (Fig. 3, T >= 8 rows).
"""

from __future__ import annotations

import warp as wp

from newton_branch.plan import symbolic
from newton_branch.plan.order import TIMES
from newton_branch.schedule.schedule import KINDS, TILE_KINDS

from . import configs
from .choose import Asked, Request, choose
from .configs import AUTO, FRAMES, TILE_BLOCK_DIMS, Configuration

WHO = "TrajectoryIKBranch"
SCHEDULES = KINDS
AUTO_CHRONO_FROM = 256  # problems: chrono from here (the paper's map: cyclic wins at B <= 64, chrono at B = 256)
AUTO_SCHEDULE = "fused"  # the paper's map: fused wins 113 of 137 trajectory cells
BLOCK_DIMS = TILE_BLOCK_DIMS  # the tile schedules' block sizes the tuner and the benchmark time on CUDA
TILE_SCHEDULES = ("fused", "cooperative")


def auto_configuration(n_problems: int) -> tuple[str, str]:
    """``(time, schedule)`` of ``"auto"`` without a tuned cell: the paper's trajectory map (Fig. 3,
    T >= 8 rows) as a rule: cyclic below ``AUTO_CHRONO_FROM`` problems, else chrono; fused."""
    return ("chrono" if n_problems >= AUTO_CHRONO_FROM else "cyclic"), AUTO_SCHEDULE


def configuration_name(time: str, schedule: str, block_dim: int | None = None) -> str:
    """``"cyclic/fused@64"``: a trajectory configuration in the one spelling (``tuning.configs``)."""
    return Configuration(FRAMES, schedule, False, block_dim, time=time).name


def parse_configuration(name: str) -> dict:
    """``"TIME/SCHEDULE[+specialize][@BLOCK_DIM]"`` (``tuning.configs.parse``) as ``TrajectoryIKBranch``
    keywords (``time``, ``schedule``, ``specialize`` where set, ``schedule_options``).

    Raises:
        ValueError: For another form, time or schedule (naming the supported ones).
    """
    try:
        return configs.parse(name, times=True).solver_options()
    except configs.ConfigurationFormError:
        raise ValueError(f"trajectory configuration {name!r}: write TIME/SCHEDULE[@BLOCK_DIM], e.g. cyclic/fused@64") from None
    except ValueError:
        raise ValueError(f"trajectory configuration {name!r}: time one of {', '.join(TIMES)}, schedule one of {', '.join(SCHEDULES)}") from None


def search_space(cuda: bool, schedules=TILE_SCHEDULES) -> list[Configuration]:
    """The trajectory configurations of ``schedules``: chrono and cyclic, on CUDA the tile schedules at
    each of ``BLOCK_DIMS`` (the CPU runs a tile with one thread: no block size there)."""
    return [Configuration(FRAMES, s, False, b, time=t) for t in TIMES for s in schedules
            for b in (BLOCK_DIMS if cuda and s in TILE_KINDS else (None,))]


def candidates(cuda: bool) -> list[str]:
    """The trajectory search space by name (``search_space``): chrono and cyclic x fused and cooperative,
    the paper's 8 candidates on CUDA."""
    return [c.name for c in search_space(cuda)]


def check(asked: Asked, who: str = WHO) -> Asked:
    """``asked`` checked: a time axis and a schedule that exist (or ``"auto"``).

    Raises:
        ValueError: Naming ``who``, the field and the supported values.
    """
    if asked.time not in (*TIMES, AUTO):
        raise ValueError(f"{who}: time {asked.time!r}; choose one of {', '.join(TIMES)} or {AUTO!r}")
    if asked.schedule not in (*SCHEDULES, AUTO):
        raise ValueError(f"{who}: schedule {asked.schedule!r}; choose one of {', '.join(SCHEDULES)} or {AUTO!r}")
    return asked


def choose_configuration(problem, batch: int, device, asked: Asked) -> tuple[Configuration, dict]:
    """Resolve ``time`` / ``schedule`` ``"auto"`` through ``choose`` over ``search_space``: the tuning cache's
    winner (or fastest gate-passing candidate within what is fixed) for the nearest tuned cell of this
    structure, horizon (``asked.frames``) and device (``newton-branch tune --frames``), else ``auto_configuration``.

    Args:
        problem: The frames ``br.Problem`` (superblocks); batch: its problems; device: the Warp device;
            asked: what the caller fixed (``check``ed) and ``frames``, the horizon.

    Returns:
        ``(Configuration, info)``: ``info`` as ``choose``'s (``source``: given, tuned or rule), with ``structure`` and ``rows``.
    Raises:
        ValueError: Without ``asked.frames``.
    """
    if asked.frames is None:
        raise ValueError(f"{WHO}: choose_configuration needs the horizon, Asked(frames=T)")
    structure = symbolic.of(problem).structure_hash(instances=False)
    rule_time, rule_schedule = auto_configuration(batch)
    fallback = Configuration(FRAMES, rule_schedule if asked.schedule == AUTO else asked.schedule,
                             time=rule_time if asked.time == AUTO else asked.time)
    space = search_space(wp.get_device(device).is_cuda, TILE_SCHEDULES if asked.schedule == AUTO else (asked.schedule,))
    config, info = choose(Request(structure, batch, 0, device, asked, fallback=fallback, candidates=space, costs=False, who=WHO))
    if info["source"] == "rule":
        info["why"] = (f"no tuned cell for {batch} problems x {asked.frames} frames on this device; the paper's trajectory map as a "
                       f"rule (cyclic below {AUTO_CHRONO_FROM} problems, else chrono; fused)")
    return config, {**info, "structure": structure, "rows": batch}
