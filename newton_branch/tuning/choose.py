"""``choose``: resolve ``order="auto"`` / ``schedule="auto"`` for one cell, from the tuning cache, else the
cost model, else the caller's rule, within what the caller fixed and outside what compiles too long."""

from __future__ import annotations

import os

import warp as wp

from newton_branch.plan import symbolic

from . import configs
from .cache import TuningCache, cell_key
from .compile_bound import default_configuration, slow_to_compile
from .configs import AUTO, Configuration
from .costmodel import shipped


def choose(structure: str, rows: int, dofs: int, device, *, frames: int | None = None, order: str = AUTO, schedule: str = AUTO,
           specialize: bool | None = None, block_dim: int | None = None, exclude=(), fallback=None,
           cache: TuningCache | str | os.PathLike | None = None, who: str = "auto", time: str = AUTO, candidates=None,
           costs: bool = True) -> tuple:
    """Resolve ``order="auto"`` / ``schedule="auto"`` for one cell: the tuning cache's winner for the nearest tuned
    cell, else the cost model's fastest prediction, else ``fallback``; always within what the caller fixed
    (``order``, ``time``, ``schedule``, ``specialize``, ``block_dim``: ``AUTO`` / ``None`` leave them free) and
    outside ``exclude`` (configuration names, e.g. too slow to compile here).

    Args:
        structure: ``SymbolicProblem.structure_hash(instances=False)``; rows, dofs: instances solved together and
            solved dofs (the cost model's features); device: the Warp device; frames: a trajectory's horizon.
        fallback: The rule's ``Configuration``; cache: a ``TuningCache``, a path, or ``None`` (the default file).
        candidates: The adapter's search space (default ``configs.candidates``); costs: whether the shipped cost
            model (fitted to single-frame IK) may rank it. With ``frames``, names are read with the time axis.

    Returns:
        ``(Configuration, info)``: ``info`` has ``source`` (given, tuned, cost model, rule), ``why``, ``configuration``.
    """
    cuda = wp.get_device(device).is_cuda
    if time != AUTO and schedule != AUTO:
        config = configs.Configuration(configs.FRAMES, schedule, bool(specialize), block_dim, time=time)
        return config, {"source": "given", "configuration": config.name, "why": "time and schedule given"}
    if order != AUTO and schedule != AUTO:
        config = configs.Configuration(order, schedule, bool(specialize), block_dim)
        return config, {"source": "given", "configuration": config.name, "why": "order and schedule given"}

    def allowed(c) -> bool:
        return ((order == AUTO or c.order == order) and (schedule == AUTO or c.schedule == schedule)
                and (specialize is None or c.specialize == bool(specialize)) and (block_dim is None or c.block_dim in (None, block_dim))
                and (time == AUTO or c.time == time) and c.name not in exclude)

    pool = [c for c in (configs.candidates(cuda=cuda) if candidates is None else candidates) if allowed(c)]
    fixed = ", ".join(f"{k}={v!r}" for k, v in (("order", order), ("time", time), ("schedule", schedule)) if v != AUTO)
    within = f" among the {len(pool)} candidates with {fixed}" if fixed else ""
    if not pool:
        raise ValueError(f"{who}: no configuration fits order={order!r}, schedule={schedule!r}, specialize={specialize!r}"
                         + (f" outside {', '.join(exclude)}" if exclude else ""))
    tc = cache if isinstance(cache, TuningCache) else TuningCache(cache)
    key = cell_key(structure, rows, frames, device)
    entry = tc.lookup(key)
    if entry is not None:
        timed = [(c.get("configuration"), c.get("ms")) for c in entry.get("candidates", ()) if c.get("gate_passed")]
        timed = [(entry["winner"], entry.get("winner_ms"))] + sorted((t for t in timed if isinstance(t[1], (int, float))), key=lambda t: t[1])
        for name, ms in timed:
            try:
                config = configs.parse(name, times=frames is not None)
            except ValueError:
                continue
            if not allowed(config):
                continue
            cell = entry["key"]["rows"]
            near = "this cell" if cell == rows else f"the nearest tuned cell ({cell} rows; this one has {rows})"
            what = "winner" if name == entry["winner"] else f"fastest gate-passing candidate{within}"
            at = f", {ms:.4g} ms" if isinstance(ms, (int, float)) else ""
            return config, {"source": "tuned", "configuration": config.name, "cache": str(tc.path), "tuned_rows": cell,
                            "why": f"the tuning cache's {what} for {near}{at} ({tc.path})"}
    ranked = [(c, ms) for c, ms in shipped().rank(pool, rows, dofs, cuda=cuda) if ms is not None] if costs else []
    if ranked:
        config, ms = ranked[0]
        return config, {"source": "cost model", "configuration": config.name, "predicted_ms": ms,
                        "why": f"no tuned cell; the cost model's fastest of {len(ranked)} predicted configurations{within}, "
                               f"{ms:.3g} ms predicted for {rows} rows x {dofs} dofs on {'CUDA' if cuda else 'the CPU'}"}
    config = fallback if fallback is not None and allowed(fallback) else pool[0]
    return config, {"source": "rule", "configuration": config.name,
                    "why": f"no tuned cell and no cost-model prediction{within}; the default rule"}


def choose_configuration(problem, n_dofs: int, n_batch: int, device, asked: dict, plan_of, block_dim: int | None = None) -> tuple:
    """Resolve ``"auto"`` for one IK problem (``choose``): the tuning cache's winner for
    its structure at the nearest tuned number of rows on ``device``, else the cost model's pick, else
    ``default_configuration``; never one ``slow_to_compile`` leaves out unless order and schedule are
    given. ``asked``: the ``order``, ``schedule``, ``specialize`` and tuning ``cache`` the caller gave;
    ``plan_of``: ``order -> plan`` of the problem (the compile-time prediction reads it).

    Returns:
        ``(Configuration, info)``: ``info`` as ``choose``'s, with ``structure`` and ``rows``.
    """
    structure = symbolic.of(problem).structure_hash(instances=False)
    d_order, d_schedule, d_specialize = default_configuration(n_dofs, n_batch, device)
    cuda = wp.get_device(device).is_cuda
    given = asked["order"] != AUTO and asked["schedule"] != AUTO
    slow = () if given else tuple(c.name for c in configs.candidates(cuda=cuda) if slow_to_compile(c, n_dofs, cuda, plan_of))
    fallback = Configuration(d_order, d_schedule, d_specialize)
    if fallback.name in slow:  # the rule's pick compiles too long here: the plan-specialised fused schedule (a small module)
        fallback = Configuration("tree", "fused", True)
    config, info = choose(structure, n_batch, n_dofs, device, **asked, block_dim=block_dim, exclude=slow, fallback=fallback,
                                 who="IKOptimizerBranch")
    return config, {**info, "structure": structure, "rows": n_batch}
