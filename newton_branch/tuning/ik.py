"""The IK policy: what ``IKOptimizerBranch``'s ``order="auto"`` / ``schedule="auto"`` may pick, and how.

* What may be asked (``check``): ``order`` (``ORDERS``), ``schedule`` (``KINDS``), ``specialize`` (a schedule
  given without it: its table-driven kernels), ``block_dim``, the tuning ``cache``.
* The candidates (``candidates``): every order x schedule, less what ``compile_bound.slow_to_compile`` leaves
  out on the device unless order and schedule are both given.
* The rule where neither the tuning cache nor the cost model speaks: ``default_configuration``.

The problem says the rest: its structure (``symbolic.of``), its solved dofs and its plans (its one tangent
set, ``choose.tangents_of``). Measurements behind the rule: docs/decisions.md, "The default configuration".
"""

from __future__ import annotations

import dataclasses
import functools

import warp as wp

from newton_branch.plan import order as orders
from newton_branch.plan import symbolic
from newton_branch.plan.planner import plan
from newton_branch.schedule.schedule import KINDS, SPECIALIZED_KINDS

from . import configs
from .choose import Asked, Request, choose, tangents_of
from .compile_bound import SPECIALIZE_MAX_DOFS, slow_to_compile
from .configs import AUTO, ORDERS, Configuration

WHO = "IKOptimizerBranch"


def candidates(cuda: bool) -> list[Configuration]:
    """The IK search space ``"auto"`` and the tuner pick from: every order x schedule of ``configs.candidates``."""
    return configs.candidates(cuda=cuda)


def default_configuration(n_dofs: int, n_batch: int, device=None) -> tuple[str, str, bool]:
    """``(order, schedule, specialize)`` where neither the tuning cache nor the cost model speaks: the tree
    plan under the plan-specialised serial schedule on CUDA and, on the CPU, up to ``SPECIALIZE_MAX_DOFS``
    solved dofs; above that on the CPU the plan-specialised instance-blocks schedule (measurements:
    docs/decisions.md, "The default configuration")."""
    del n_batch  # one rule for every batch measured so far
    if n_dofs <= SPECIALIZE_MAX_DOFS or wp.get_device(device).is_cuda:
        return "tree", "serial", True
    return "tree", "instance_blocks", True


def check(asked: Asked, who: str = WHO) -> Asked:
    """``asked`` checked, with ``specialize=False`` where a schedule is given without it.

    Raises:
        ValueError: Naming ``who`` and the field: an order or schedule that does not exist, ``specialize``
            with a schedule that has no plan-specialised kernels.
    """
    if asked.order not in (*ORDERS, AUTO):
        raise ValueError(f"{who}: order {asked.order!r}; choose one of {', '.join(ORDERS)} or {AUTO!r}")
    if asked.schedule not in (*KINDS, AUTO):
        raise ValueError(f"{who}: schedule {asked.schedule!r}; choose one of {', '.join(KINDS)} or {AUTO!r}")
    if asked.specialize is None and asked.schedule != AUTO:
        asked = dataclasses.replace(asked, specialize=False)
    if asked.specialize and asked.schedule != AUTO and asked.schedule not in SPECIALIZED_KINDS:
        raise ValueError(f"{who}: specialize=True needs one of the schedules {', '.join(SPECIALIZED_KINDS)} (got {asked.schedule!r})")
    return asked


def plans(problem):
    """``order -> plan`` of an IK problem over its tangent set (``br.order.tree`` / ``dense``), each planned once."""
    u = tangents_of(problem)
    return functools.cache(lambda order: plan(problem, getattr(orders, order)(u)))


def choose_configuration(problem, batch: int, device, asked: Asked) -> tuple[Configuration, dict]:
    """Resolve ``"auto"`` for one IK problem (``choose``): the tuning cache's winner for its structure at the
    nearest tuned number of rows on ``device``, else the cost model's pick, else ``default_configuration``;
    never one ``slow_to_compile`` leaves out unless order and schedule are given.

    Args:
        problem: The ``br.Problem`` (its tangent set's robot: the solved dofs); batch: its rows ``n_batch``.
        device: The Warp device; asked: what the caller fixed (``check``ed), ``plan_of`` where it planned.

    Returns:
        ``(Configuration, info)``: ``info`` as ``choose``'s, with ``structure`` and ``rows``.
    """
    structure = symbolic.of(problem).structure_hash(instances=False)
    n_dofs = tangents_of(problem).robot.n_dofs
    cuda = wp.get_device(device).is_cuda
    given = asked.order != AUTO and asked.schedule != AUTO
    plan_of = asked.plan_of or plans(problem)
    space = candidates(cuda)
    slow = () if given else tuple(c.name for c in space if slow_to_compile(c, n_dofs, cuda, plan_of))
    fallback = Configuration(*default_configuration(n_dofs, batch, device))
    if fallback.name in slow:  # the rule's pick compiles too long here: the plan-specialised fused schedule (a small module)
        fallback = Configuration("tree", "fused", True)
    config, info = choose(Request(structure, batch, n_dofs, device, asked, exclude=slow, fallback=fallback, candidates=space, who=WHO))
    return config, {**info, "structure": structure, "rows": batch}
