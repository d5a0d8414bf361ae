"""``newton-branch tune ROBOT --batch B ... --frames T ...``: measure the trajectory configurations of one
robot per (problems B, frames T) and record each cell's winner in the tuning cache, where
``TrajectoryIKBranch(time="auto", schedule="auto")`` finds it (``tuning.trajectory.choose_configuration``).

Per cell: the waypoint task of ``newton-branch traj ROBOT --frames T --problems B`` (``apps/trajectories``);
native ``TrajectoryIKDense`` solves it (the reference); every candidate (``tuning.trajectory.candidates``:
chrono and cyclic x fused and cooperative, on CUDA at block sizes 64 and 128) is timed under the protocol
(one eager solve, then a CUDA graph: 3 warm and 10 timed replays, median; the CPU: eager solves) and gated
against native (final costs within 0.2%, the linear-solve gate of its last iteration); the fastest that passes
is recorded with every candidate's time, keyed by the problem's structure hash, B, T, the device, its driver
and the versions. A candidate whose arrays do not fit the device is recorded with its error, not compiled.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from newton_branch.verify import trajectory as verify_trajectory


def tune_trajectories(source, batches: Sequence[int], frames: Sequence[int], *, floating=None, end_effectors=None, device=None,
                      budget: float | None = None, candidates=None, cache=None, seed: int = 0,
                      log: Callable[[str], None] | None = None) -> dict:
    """The trajectory half of ``apps.tune.tune`` (which validates ``batches`` and ``budget``); the same
    record, each cell with ``frames``."""
    from newton_branch.tuning import cache as tuning
    from newton_branch.tuning.trajectory import candidates as space_of
    from newton_branch.tuning.trajectory import parse_configuration

    from . import trajectories
    from .tune_cells import finish_cell, finish_record

    log = log or (lambda _msg: None)
    frames = [int(t) for t in frames]
    if min(frames) < 2:
        raise ValueError(f"tune: frames {frames}; a trajectory has at least 2 frames")
    names = list(candidates) if candidates else None
    for name in names or ():
        parse_configuration(name)  # every name checked before anything compiles
    t0 = time.perf_counter()
    tc = cache if isinstance(cache, tuning.TuningCache) else tuning.TuningCache(cache)
    cells = [(B, T) for B in batches for T in frames]
    record, model_device = None, None
    for k, (B, T) in enumerate(cells):
        cell_t0 = time.perf_counter()
        share = None if budget is None else (budget - (cell_t0 - t0)) / (len(cells) - k)
        task = trajectories.TrajectoryTask(robot=source, frames=T, problems=B, floating=floating,
                                           end_effectors=tuple(end_effectors) if end_effectors else None, seed=seed, solver="native")
        prep = trajectories.prepare(task, device)
        if record is None:
            model_device = prep.loaded.model.device
            record = {"robot": source.name, "robot_file": prep.loaded.path, "device": str(model_device), **tuning.device_identity(model_device),
                      "cache": str(tc.path), "budget_s": budget, "iterations": task.iterations, "cells": [], "stopped": False}
        space = names or space_of(model_device.is_cuda)
        log(f"B={B} T={T}: native reference ...")
        native = trajectories.solve(prep)
        native_ms = native.timing.median_ms
        log(f"B={B} T={T}: native {native_ms:.4g} ms per solve")
        cell = {"batch": B, "frames": T, "rows": B, "native_ms": native_ms, "candidates": [], "pruned": [], "skipped": []}
        structure = None
        for i, name in enumerate(space):
            if share is not None and time.perf_counter() - cell_t0 >= share:
                cell["skipped"] = list(space[i:])
                record["stopped"] = True
                log(f"B={B} T={T}: budget share of {share:.0f} s spent; {len(space) - i} candidate(s) skipped")
                break
            log(f"B={B} T={T} [{i + 1}/{len(space)}] {name} ...")
            try:
                run = trajectories.solve(prep.with_solver("branch", {**parse_configuration(name), "compile": "wait"}))
            except (ValueError, NotImplementedError, RuntimeError) as exc:
                cell["candidates"].append({"configuration": name, "error": f"{type(exc).__name__}: {exc}"})
                log(f"B={B} T={T} [{i + 1}/{len(space)}] {name}: failed ({exc})")
                continue
            verdict = verify_trajectory.gate_verdict(run.costs, native.costs, run.solver)
            structure = structure or run.solver.configuration["structure"]
            ms = run.timing.median_ms
            compile_s = run.solver.solver.report()["compile_seconds"]
            cell["candidates"].append({"configuration": name, "ms": ms, "compile_s": compile_s, "gate_passed": verdict["passed"],
                                       "gate": verdict})
            log(f"B={B} T={T} [{i + 1}/{len(space)}] {name}: {ms:.4g} ms ({native_ms / ms:.2f}x native), "
                f"gate {'pass' if verdict['passed'] else 'FAIL'}")
        finish_cell(cell, cell_t0, tc, tuning.cell_key(structure, B, T, model_device),
                    {"robot": source.name, "batch": B, "frames": T}, f"B={B} T={T}", log)
        record["cells"].append(cell)
    return finish_record(record, tc, t0, log)
