"""``newton-branch tune`` / ``newton_branch.tune``: measure the configurations of one robot's IK per batch
size and record the winner in the tuning cache (``tuning.cache``), where ``order="auto"`` /
``schedule="auto"`` find it.

Per cell (batch ``B``, ``B x starts`` LM rows): native (``IKSolverNative``) solves the scene ``newton-branch ik
ROBOT --batch B`` would solve, as the matched-accuracy reference; the candidates (``tuning.ik.candidates``
or ``candidates=``) lose those ``tuning.compile_bound.slow_to_compile`` leaves out (on CUDA: predicted to
compile cold for longer than native's first call) and those whose plan storage exceeds the device's memory; the rest, the cost model's predicted fastest first, are timed under the
benchmark protocol (``scenes.solve``; the CPU: the median of ``repeats`` eager solves) and gated against
native; the fastest that passes is recorded with every candidate's time, keyed by the problem's structure,
the rows, the device, its driver and the versions.

``budget`` [s] bounds the whole run: each cell gets an equal share of what is left, a candidate starts only
while its cell's share lasts, and the candidates not reached are listed as skipped.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from .tune_cells import finish_cell, finish_record

STARTS, ITERATIONS = 17, 24  # the paper's protocol, as newton-branch ik
CPU_REPEATS = 10  # timed eager solves per candidate on the CPU (CUDA: the protocol's replays)


def _configurations(candidates, cuda: bool):
    from newton_branch.tuning import configs
    from newton_branch.tuning.ik import candidates as space_of

    if candidates is None:
        return space_of(cuda)
    out = [configs.parse(c) if isinstance(c, str) else c for c in candidates]
    if not out:
        raise ValueError("tune: candidates is empty; name at least one configuration such as 'tree/serial+specialize'")
    return out


def _pruned(config, rows: int, dofs: int, plan_of: Callable | None, free_bytes: int | None, cuda: bool) -> str | None:
    """Why ``config`` is not worth compiling for this cell, or ``None``: too slow to compile on this
    device (``tuning.compile_bound.slow_to_compile``, on CUDA with the plan's predicted compile time), or, on CUDA,
    its plan's storage for all rows (``plan_of(order)``'s report, bytes) above the device's free memory."""
    from newton_branch.tuning.compile_bound import slow_to_compile

    why = slow_to_compile(config, dofs, cuda, plan_of)
    if why:
        return why
    if plan_of is not None and free_bytes is not None:
        storage = int(plan_of(config.order).report().as_dict()["storage_bytes_total"])
        if storage > free_bytes:
            return f"plan storage {storage / 2**30:.2f} GiB for {rows} rows exceeds the device's free {free_bytes / 2**30:.2f} GiB"
    return None


def _plans(loaded, links, rows: int) -> Callable:
    """``order -> plan`` of the IK problem of all ``rows`` on the robot (planned once per order; no
    kernel exists): its report's storage and its generated text's size prune candidates."""
    import functools

    import newton_branch as br

    from .problems import ik_problem

    robot = loaded.articulation
    ik = ik_problem(robot, instances=rows, end_effectors=[robot.body_index(link) for link in links])

    @functools.cache
    def plan_of(order: str):
        return br.plan(ik.problem, getattr(br.order, order)(ik.u))

    return plan_of


def tune(robot: str | None = None, batches: Sequence[int] = (64,), *, frames: Sequence[int] | None = None, floating: bool | None = None,
         end_effectors: Sequence[str] | None = None, device: str | None = None, budget: float | None = None, candidates=None,
         cache=None, seed: int = 0, starts: int = STARTS, iterations: int = ITERATIONS, repeats: int | None = None,
         log: Callable[[str], None] | None = None) -> dict:
    """Tune IK on ``robot`` per batch size (with ``frames``: trajectory IK per batch and horizon, ``apps.tune_trajectory``).

    Args:
        robot: A shipped robot name, a URDF/MJCF file or a Newton bundled asset (default ``quadruped.urdf``).
        batches: Problems solved together, one cell each; frames: trajectory horizons (then ``TIME/SCHEDULE`` names).
        floating, end_effectors, device: As ``newton-branch ik``; budget: seconds for the whole run (default: none).
        candidates: Configuration names or ``Configuration`` objects (default: the device's whole search space).
        cache: Tuning cache path or ``TuningCache``; seed, starts, iterations, repeats: the protocol's; log: progress.

    Returns:
        The record: robot, device, cache, budget_s, elapsed_s, stopped, cells (each native_ms, winner, candidates, ...).

    Raises:
        ValueError: A batch < 1, a budget <= 0, a horizon < 2, an unknown configuration, robot or link (before any compile).
    """
    import warp as wp

    from newton_branch.tuning import cache as tuning
    from newton_branch.tuning.costmodel import shipped

    from . import scenes
    from .scene_common import resolve_robot
    from .scene_files import Scene
    from .scene_gate import gate

    log = log or (lambda _msg: None)
    batches = [int(b) for b in batches]
    if not batches or min(batches) < 1:
        raise ValueError(f"tune: batches {batches}; give one or more batch sizes >= 1")
    if budget is not None and not budget > 0:
        raise ValueError(f"tune: budget {budget!r}; give a positive number of seconds")
    t0 = time.perf_counter()
    source = resolve_robot(robot)
    if frames:
        from .tune_trajectory import tune_trajectories

        return tune_trajectories(source, batches, frames, floating=floating, end_effectors=end_effectors, device=device, budget=budget,
                                 candidates=candidates, cache=cache, seed=seed, log=log)
    scene = Scene(name=source.name, robot=source.path, floating=source.floating if floating is None else floating,
                  end_effectors=tuple(end_effectors) if end_effectors else source.end_effectors, batch=batches[0],
                  starts=starts, iterations=iterations, seed=seed)
    tc = cache if isinstance(cache, tuning.TuningCache) else tuning.TuningCache(cache)
    prep = scenes.prepare(scene, device)  # every name checked before anything compiles
    model_device = prep.loaded.model.device
    cuda = model_device.is_cuda
    space = _configurations(candidates, cuda)
    ident = tuning.device_identity(model_device)
    record = {"robot": source.name, "robot_file": prep.loaded.path, "device": str(model_device), **ident, "cache": str(tc.path),
              "budget_s": budget, "starts": starts, "iterations": iterations, "cells": [], "stopped": False}
    repeats = repeats or CPU_REPEATS
    for k, B in enumerate(batches):
        cell_t0 = time.perf_counter()
        share = None if budget is None else (budget - (cell_t0 - t0)) / (len(batches) - k)
        prep = scenes.prepare(scene.replace(batch=B), device) if B != prep.n else prep
        rows = B * starts
        dofs = prep.loaded.articulation.n_dofs
        log(f"B={B} ({rows} rows, {dofs} dofs): native reference ...")
        native = scenes.solve(prep, "native", {}, repeats=repeats)
        native_ms = native.time_per_solve * 1e3
        log(f"B={B}: native {native_ms:.4g} ms per solve")
        pruned, ranked = [], []
        plan_of = _plans(prep.loaded, prep.links, rows) if cuda else None
        free = wp.get_device(model_device).free_memory if cuda else None
        for c in space:
            why = _pruned(c, rows, dofs, plan_of, free, cuda)
            if why:
                pruned.append({"configuration": c.name, "why": why})
            else:
                ranked.append(c)
        ranked = shipped().rank(ranked, rows, dofs, cuda=cuda)
        cell = {"batch": B, "rows": rows, "native_ms": native_ms, "candidates": [], "pruned": pruned, "skipped": []}
        structure = None
        for i, (c, predicted) in enumerate(ranked):
            spent = time.perf_counter() - cell_t0
            if share is not None and spent >= share:
                cell["skipped"] = [p[0].name for p in ranked[i:]]
                record["stopped"] = True
                log(f"B={B}: budget share of {share:.0f} s spent; {len(ranked) - i} candidate(s) skipped")
                break
            log(f"B={B} [{i + 1}/{len(ranked)}] {c.name}" + (f" (predicted {predicted:.3g} ms)" if predicted is not None else "") + " ...")
            try:
                run = scenes.solve(prep, "branch", {**c.solver_options(), "compile": "wait"}, repeats=repeats)  # its own compile timed
            except (ValueError, NotImplementedError, RuntimeError) as exc:
                cell["candidates"].append({"configuration": c.name, "error": f"{type(exc).__name__}: {exc}", "predicted_ms": predicted})
                log(f"B={B} [{i + 1}/{len(ranked)}] {c.name}: failed ({exc})")
                continue
            passed, reason = gate(run, native)
            structure = structure or run.solver_obj.configuration["structure"]
            ms = run.time_per_solve * 1e3
            cell["candidates"].append({"configuration": c.name, "ms": ms, "compile_s": run.compile_seconds, "gate_passed": passed,
                                       "gate": reason, "predicted_ms": predicted})
            log(f"B={B} [{i + 1}/{len(ranked)}] {c.name}: {ms:.4g} ms ({native_ms / ms:.2f}x native), compile {run.compile_seconds:.1f} s, "
                f"gate {'pass' if passed else 'FAIL: ' + reason}")
            del run
        finish_cell(cell, cell_t0, tc, tuning.cell_key(structure, rows, None, model_device),
                    {"robot": source.name, "batch": B, "starts": starts}, f"B={B}", log)
        record["cells"].append(cell)
    return finish_record(record, tc, t0, log)


def format_record(record: dict) -> str:
    """The record as a table per cell: every timed candidate, the winner marked."""
    lines = [f"robot  {record['robot']} on {record['device']} ({record['device_name']}; {record['driver']})"]
    for cell in record["cells"]:
        horizon = f", T = {cell['frames']}" if cell.get("frames") else f" ({cell['rows']} rows)"
        lines.append(f"\nB = {cell['batch']}{horizon}: native {cell['native_ms']:.4g} ms")
        lines.append(f"  {'configuration':36}{'ms':>10}{'x native':>10}{'compile s':>11}  gate")
        for c in sorted(cell["candidates"], key=lambda c: c.get("ms", float("inf"))):
            if "error" in c:
                lines.append(f"  {c['configuration']:36}{'-':>10}{'-':>10}{'-':>11}  error: {c['error']}")
                continue
            mark = " <- winner" if c["configuration"] == cell["winner"] else ""
            lines.append(f"  {c['configuration']:36}{c['ms']:>10.4g}{cell['native_ms'] / c['ms']:>10.2f}{c['compile_s']:>11.1f}  "
                         f"{'pass' if c['gate_passed'] else 'FAIL'}{mark}")
        if cell["pruned"]:
            lines.append(f"  pruned: {', '.join(p['configuration'] for p in cell['pruned'])} ({cell['pruned'][0]['why']})")
        if cell["skipped"]:
            lines.append(f"  skipped (budget): {', '.join(cell['skipped'])}")
    lines.append(f"\ncache  {record['cache']}; {record['elapsed_s']:.0f} s" + (" (stopped at the budget)" if record["stopped"] else ""))
    return "\n".join(lines)
