"""``choose``: resolve ``order="auto"`` / ``schedule="auto"`` for one cell, from the tuning cache, else the
cost model, else the caller's rule, within what the caller fixed and outside what compiles too long.

``Asked`` is what a caller fixed (with what the problem cannot say: a trajectory's horizon); ``Request`` is
one cell's question to ``choose``. The applications' policies build both from a ``br.Problem``:
``tuning.ik``, ``tuning.contact`` and ``tuning.trajectory``, each with ``choose_configuration(problem, batch,
device, asked) -> (Configuration, info)``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import warp as wp

from newton_branch.problem.blocksets import TangentSet

from . import configs
from .cache import TuningCache, cell_key
from .configs import AUTO, Configuration
from .costmodel import shipped


@dataclass(frozen=True)
class Asked:
    """What the caller of a ``choose_configuration`` fixed; ``AUTO`` / ``None`` leave a field to the choice.

    Attributes:
        order: The plan, ``"tree"`` or ``"dense"`` (IK, contact); time: a trajectory's time axis (``TIMES``).
        schedule: A ``br.Schedule`` kind; specialize: plan-specialised kernels; block_dim: a tile schedule's block size.
        cache: The tuning cache read: a ``TuningCache``, a path, or ``None`` (the default file).
        frames: A trajectory's horizon ``T``, the cache cell's (its problem holds superblocks of frames, not ``T``).
        plan_of: IK: ``order -> plan`` of the problem where the caller planned already (``tuning.ik.plans``);
            ``None``: planned from the problem where the compile bound needs a plan.
    """

    order: str = AUTO
    time: str = AUTO
    schedule: str = AUTO
    specialize: bool | None = None
    block_dim: int | None = None
    cache: TuningCache | str | os.PathLike | None = None
    frames: int | None = None
    plan_of: Callable | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class Request:
    """One cell's question to ``choose``.

    Attributes:
        structure: ``SymbolicProblem.structure_hash(instances=False)``; rows, dofs: instances solved together and
            solved dofs (the cost model's features); device: the Warp device.
        asked: What the caller fixed (``Asked``; with ``frames``, names are read with the time axis).
        exclude: Configuration names left out (e.g. too slow to compile here); fallback: the rule's ``Configuration``.
        candidates: The application's search space (``None``: ``configs.candidates``); costs: whether the shipped
            cost model (fitted to single-frame IK) may rank it; who: the solver named in errors.
    """

    structure: str
    rows: int
    dofs: int
    device: object
    asked: Asked = Asked()
    exclude: Sequence[str] = ()
    fallback: Configuration | None = None
    candidates: Sequence[Configuration] | None = None
    costs: bool = True
    who: str = "auto"


def tangents_of(problem) -> TangentSet:
    """The one joint-tangent set (``br.tangents``) the terms of ``problem`` bind, directly, through its twists or
    its dofs: the unknowns whose robot's ``n_dofs`` are the solved dofs and whose orders plan the problem.

    Raises:
        ValueError: For a problem that binds no tangent set, or several.
    """
    found = {}
    for term in problem.terms:
        for sl in term.spec.samples:
            u = sl.base if isinstance(sl.base, TangentSet) else getattr(sl.base, "tangents", None)
            if isinstance(u, TangentSet):
                found[u.key] = u
    if len(found) != 1:
        raise ValueError(f"choose_configuration: the problem binds {len(found)} joint-tangent sets (br.tangents); "
                         f"the IK and contact choices read exactly one")
    return next(iter(found.values()))


def choose(request: Request) -> tuple[Configuration, dict]:
    """Resolve ``order="auto"`` / ``schedule="auto"`` for one cell (``Request``): the tuning cache's winner for the
    nearest tuned cell, else the cost model's fastest prediction, else the request's ``fallback``; always within
    what the caller fixed (``request.asked``: ``order``, ``time``, ``schedule``, ``specialize``, ``block_dim``)
    and outside ``request.exclude``.

    Returns:
        ``(Configuration, info)``: ``info`` has ``source`` (given, tuned, cost model, rule), ``why``, ``configuration``.
    """
    r, a = request, request.asked
    order, time, schedule, specialize, block_dim, exclude = a.order, a.time, a.schedule, a.specialize, a.block_dim, tuple(r.exclude)
    cuda = wp.get_device(r.device).is_cuda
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

    pool = [c for c in (configs.candidates(cuda=cuda) if r.candidates is None else r.candidates) if allowed(c)]
    fixed = ", ".join(f"{k}={v!r}" for k, v in (("order", order), ("time", time), ("schedule", schedule)) if v != AUTO)
    within = f" among the {len(pool)} candidates with {fixed}" if fixed else ""
    if not pool:
        raise ValueError(f"{r.who}: no configuration fits order={order!r}, schedule={schedule!r}, specialize={specialize!r}"
                         + (f" outside {', '.join(exclude)}" if exclude else ""))
    tc = a.cache if isinstance(a.cache, TuningCache) else TuningCache(a.cache)
    key = cell_key(r.structure, r.rows, a.frames, r.device)
    entry = tc.lookup(key)
    if entry is not None:
        timed = [(c.get("configuration"), c.get("ms")) for c in entry.get("candidates", ()) if c.get("gate_passed")]
        timed = [(entry["winner"], entry.get("winner_ms"))] + sorted((t for t in timed if isinstance(t[1], (int, float))), key=lambda t: t[1])
        for name, ms in timed:
            try:
                config = configs.parse(name, times=a.frames is not None)
            except ValueError:
                continue
            if not allowed(config):
                continue
            cell = entry["key"]["rows"]
            near = "this cell" if cell == r.rows else f"the nearest tuned cell ({cell} rows; this one has {r.rows})"
            what = "winner" if name == entry["winner"] else f"fastest gate-passing candidate{within}"
            at = f", {ms:.4g} ms" if isinstance(ms, (int, float)) else ""
            return config, {"source": "tuned", "configuration": config.name, "cache": str(tc.path), "tuned_rows": cell,
                            "why": f"the tuning cache's {what} for {near}{at} ({tc.path})"}
    ranked = [(c, ms) for c, ms in shipped().rank(pool, r.rows, r.dofs, cuda=cuda) if ms is not None] if r.costs else []
    if ranked:
        config, ms = ranked[0]
        return config, {"source": "cost model", "configuration": config.name, "predicted_ms": ms,
                        "why": f"no tuned cell; the cost model's fastest of {len(ranked)} predicted configurations{within}, "
                               f"{ms:.3g} ms predicted for {r.rows} rows x {r.dofs} dofs on {'CUDA' if cuda else 'the CPU'}"}
    config = r.fallback if r.fallback is not None and allowed(r.fallback) else pool[0]
    return config, {"source": "rule", "configuration": config.name,
                    "why": f"no tuned cell and no cost-model prediction{within}; the default rule"}
