"""The contact policy: what ``SolverSteelBranch``'s ``order="auto"`` / ``schedule="auto"`` may pick for one size
group's inertia problem, and how.

* What may be asked (``check``): ``order`` (``ORDERS``), ``schedule`` (``KINDS``), ``specialize``, ``block_dim``
  and the tuning ``cache``; what is fixed must be a configuration (``rule`` builds it).
* The candidates (``candidates``): every order x schedule of ``configs.candidates`` (each gives ``H^-1``
  exactly under Steel's immediate response).
* The rule without a tuned cell (the cost model is fitted to IK solves and is not asked): ``rule``, the
  paper's dense plan under the levels schedule.

The problem (the group's body-inertia problem) says its structure and its dofs (its tangent set's robot).
"""

from __future__ import annotations

import dataclasses

import warp as wp

from newton_branch.plan import symbolic
from newton_branch.schedule.schedule import KINDS, TILE_KINDS

from . import configs
from .choose import Asked, Request, choose, tangents_of
from .configs import AUTO, Configuration

WHO = "SolverSteelBranch"


def candidates(cuda: bool) -> list[Configuration]:
    """The contact search space ``"auto"`` may pick from: every order x schedule of ``configs.candidates``
    (each gives ``H^-1`` exactly under Steel's immediate response)."""
    return configs.candidates(cuda=cuda)


def rule(order: str = AUTO, schedule: str = AUTO, specialize: bool | None = None, block_dim: int | None = None) -> Configuration:
    """``"auto"`` without a tuned cell: the paper's dense plan under the levels schedule (the adapter's
    default), plan-specialised serial where ``specialize`` is asked, within what is fixed.

    Raises:
        ValueError: Where what is fixed is no configuration (``Configuration``'s message).
    """
    schedule = schedule if schedule != AUTO else ("serial" if specialize else "levels")
    return Configuration("dense" if order == AUTO else order, schedule, bool(specialize), block_dim if schedule in TILE_KINDS else None)


def check(asked: Asked, who: str = WHO) -> Asked:
    """``asked`` (with ``order`` or ``schedule`` ``"auto"``) checked: a schedule that exists, and what is fixed a
    configuration (``rule``).

    Raises:
        ValueError: Naming ``who`` and the schedule, or the configuration's fault.
    """
    if asked.schedule not in (*KINDS, AUTO):
        raise ValueError(f"{who}: schedule {asked.schedule!r}; choose one of {', '.join(KINDS)} or {AUTO!r}")
    rule(asked.order, asked.schedule, asked.specialize, asked.block_dim)
    return asked


def choose_configuration(problem, batch: int, device, asked: Asked) -> tuple[Configuration, dict]:
    """Resolve ``order`` / ``schedule`` ``"auto"`` for one size group's inertia problem through ``choose`` over
    ``candidates``: the tuning cache's winner for its structure at the nearest tuned instance count on
    ``device``, else ``rule``; a ``block_dim`` asked for is kept on a tile schedule.

    Args:
        problem: The group's body-inertia ``br.Problem``; batch: its instances; device: the Warp device;
            asked: what the caller fixed (``check``ed).

    Returns:
        ``(Configuration, info)``: ``info`` as ``choose``'s, with ``structure`` and ``rows``.
    """
    structure = symbolic.of(problem).structure_hash(instances=False)
    dofs = tangents_of(problem).robot.n_dofs
    fallback = rule(asked.order, asked.schedule, asked.specialize, asked.block_dim)
    config, info = choose(Request(structure, batch, dofs, device, asked, fallback=fallback, candidates=candidates(wp.get_device(device).is_cuda),
                                  costs=False, who=WHO))
    if asked.block_dim is not None and config.schedule in TILE_KINDS and config.block_dim is None:
        config = dataclasses.replace(config, block_dim=asked.block_dim)  # the block size asked for (schedule_options)
    if info["source"] == "rule":
        info["why"] = f"no tuned cell for this group's {batch} instances x {dofs} dofs; the default rule ({config.name})"
    return config, {**info, "structure": structure, "rows": batch}
