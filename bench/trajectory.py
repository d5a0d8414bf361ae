"""Trajectory IK benchmark (paper Fig. 3 T >= 8 rows, Fig. 5 h-n): native ``TrajectoryIKDense`` against
``TrajectoryIKBranch`` under every (time, schedule, block size) on the waypoint-tracking task.

Per robot, problems B and frames T: the task of ``newton_branch/apps/trajectories.py`` (30 Hz, 32 LM
iterations, single start, frame 0 fixed), timed under the protocol of DESIGN.md (one eager call, then a
CUDA graph: 3 warm and 10 timed replays, median; the whole solve including the native assembly). Every
branch row is gated against the cell's native row: final costs within 0.2% per trajectory (the
matched-accuracy gate's cost criterion) and the linear-solve gate of its last iteration (relative
residual < 1e-4, step error < 5e-4 against a float64 block-Thomas solve). A cell whose arrays do not
fit the device's free memory is recorded as out of memory before anything compiles.

    python bench/trajectory.py [--robots ur10 fr3 ...] [--problems 1 16 64 256] [--frames 8 32 128 512 2048]
                               [--configs cyclic/fused@64 ...] [--device D] [--time-limit S] [--out DIR]

Writes ``DIR/trajectory.json`` (GPU name, driver, versions, date, every row; ``trajectory.partial.json`` after
every cell until the sweep ends) and ``DIR/trajectory.png``
(ms per solve against T at the smallest B, one panel per robot). Default DIR:
``bench/results/<gpu>/trajectory``. PyRoki rows are not part of this script yet.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from newton_branch.adapters.trajectory import candidates as trajectory_candidates

ROOT = Path(__file__).resolve().parents[1]
ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")
PROBLEMS = (1, 16, 64, 256)
FRAMES = (8, 32, 128, 512, 2048)
CONFIGS = tuple(trajectory_candidates(cuda=True))  # the paper's 8: chrono|cyclic x fused|cooperative x block 64|128


def log(msg: str) -> None:
    print(msg, flush=True)


def parse_config(name: str) -> dict:
    """``"cyclic/fused@64"`` as ``TrajectoryIKBranch`` keywords (``adapters.trajectory.parse_configuration``)."""
    from newton_branch.adapters.trajectory import parse_configuration

    try:
        return parse_configuration(name)
    except ValueError as exc:
        raise ValueError(f"--configs: {exc}") from None


def machine_info(device) -> dict:
    import importlib.util

    spec = importlib.util.spec_from_file_location("_solve_map", ROOT / "bench" / "solve_map.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.machine_info(device)


def run_row(prep, solver: str, options: dict, native_costs=None) -> dict:
    """One timed solve of ``prep`` with the registry's ``solver``; its row (gated when ``native_costs``)."""
    from newton_branch.adapters.trajectory import gate
    from newton_branch.apps import trajectories

    prep = prep.with_solver(solver, options)
    try:
        result = trajectories.solve(prep)
    except ValueError as exc:
        if "memory budget" in str(exc):
            return {"status": "out_of_memory", "reason": str(exc)}
        raise
    s = trajectories.summary(result)
    row = {"status": "ok", "ms": result.timing.median_ms, "times_ms": list(result.timing.ms), "timing": result.timing.describe(),
           "costs": result.costs.tolist(), "position_error": s["position_error"], "kb": s["kb"], "block_width": s["block_width"],
           "construct_seconds": result.construct_seconds, "first_call_seconds": result.first_call_seconds,
           "linear_gate": gate.of_solver(result.solver)}
    for k in ("plan", "workspace_bytes", "compile_seconds", "modules_compiled"):
        if k in s:
            row[k] = s[k]
    if native_costs is not None:
        row["gate"] = trajectories.gate_verdict(result.costs, native_costs, result.solver)
    return row


def run(args, machine: dict, checkpoint=None) -> dict:
    """Every row of the sweep on ``machine`` (``machine_info``); ``checkpoint(rows)``, if given, after every cell (a GPU machine can be
    taken back mid-run: what was measured stays on disk)."""
    from newton_branch.apps import trajectories
    from newton_branch.apps.scenes import resolve_robot

    t_start = time.perf_counter()
    rows, stopped = [], None
    for robot in args.robots:
        for B in args.problems:
            for T in args.frames:
                if args.time_limit and time.perf_counter() - t_start > args.time_limit:
                    stopped = f"time limit {args.time_limit} s reached before {robot} B={B} T={T}"
                    break
                task = trajectories.TrajectoryTask(robot=resolve_robot(robot), frames=T, problems=B, seed=args.seed,
                                                   iterations=args.iterations, solver="native")
                prep = trajectories.prepare(task, args.device)
                cell = {"robot": robot, "B": B, "T": T}
                native = run_row(prep, "native", {})
                rows.append({**cell, "config": "native", **native})
                log(f"{robot:9s} B={B:<4d} T={T:<5d} native        {native.get('ms', float('nan')):9.3f} ms  {native['status']}")
                ref = np.asarray(native["costs"]) if native["status"] == "ok" else None
                for config in args.configs:
                    row = run_row(prep, "branch", parse_config(config), ref)
                    rows.append({**cell, "config": config, **row})
                    verdict = "" if "gate" not in row else ("gate ok" if row["gate"]["passed"] else f"GATE FAIL {row['gate']}")
                    log(f"{robot:9s} B={B:<4d} T={T:<5d} {config:13s} {row.get('ms', float('nan')):9.3f} ms  {row['status']} {verdict}")
                if checkpoint:
                    checkpoint(rows)
            if stopped:
                break
        if stopped:
            break
    return {"benchmark": "trajectory", "machine": machine, "protocol": {
        "iterations": args.iterations, "warm": 3, "timed": trajectories.TIMED, "task": trajectories.__doc__.split("\n\n")[1].strip(),
        "cost_gate": trajectories.COST_GATE, "linear_gate": {"relative_residual": 1e-4, "step_error": 5e-4}},
        "robots": list(args.robots), "problems": list(args.problems), "frames": list(args.frames), "configs": list(args.configs),
        "rows": rows, "winners": winners(rows), "stopped": stopped}


def winners(rows) -> dict:
    """Per cell ``robot/B/T``: the fastest gate-passing branch row, native's time and the ratio."""
    out = {}
    for key in sorted({(r["robot"], r["B"], r["T"]) for r in rows}):
        cell = [r for r in rows if (r["robot"], r["B"], r["T"]) == key]
        native = next((r for r in cell if r["config"] == "native" and r["status"] == "ok"), None)
        passing = [r for r in cell if r["config"] != "native" and r["status"] == "ok" and r.get("gate", {}).get("passed")]
        best = min(passing, key=lambda r: r["ms"]) if passing else None
        out["/".join(map(str, key))] = {"config": best["config"] if best else None, "branch_ms": best["ms"] if best else None,
                                        "native_ms": native["ms"] if native else None,
                                        "native_over_branch": native["ms"] / best["ms"] if best and native else None}
    return out


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robots = result["robots"]
    B = min(result["problems"])
    fig, axes = plt.subplots(1, len(robots), figsize=(4 * len(robots), 3.5), squeeze=False)
    for ax, robot in zip(axes[0], robots):
        rows = [r for r in result["rows"] if r["robot"] == robot and r["B"] == B and r["status"] == "ok"]
        for config in ["native", *result["configs"]]:
            pts = sorted((r["T"], r["ms"]) for r in rows if r["config"] == config)
            if pts:
                ax.plot(*zip(*pts), marker="o", lw=2.0 if config == "native" else 1.0, label=config)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_title(f"{robot}, B = {B}")
        ax.set_xlabel("frames T")
        ax.set_ylabel("ms per 32-iteration solve")
    axes[0][0].legend(fontsize=6)
    fig.suptitle(f"trajectory IK on {result['machine'].get('gpu') or result['machine'].get('device')}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def card_folder(gpu: str | None) -> str:
    """``bench/results/<folder>``: ``h100``, ``h200`` for those cards, else the name in lower case with dashes."""
    if not gpu:
        return "cpu"
    for card in ("H100", "H200"):
        if card in gpu:
            return card.lower()
    return gpu.lower().replace(" ", "-")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", nargs="+", default=list(ROBOTS))
    p.add_argument("--problems", nargs="+", type=int, default=list(PROBLEMS))
    p.add_argument("--frames", nargs="+", type=int, default=list(FRAMES))
    p.add_argument("--configs", nargs="+", default=list(CONFIGS))
    p.add_argument("--iterations", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default=None)
    p.add_argument("--time-limit", type=float, default=None, metavar="S", help="start no new cell after S seconds (recorded)")
    p.add_argument("--out", default=None, metavar="DIR")
    args = p.parse_args(argv)
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    args.device = args.device or ("cuda:0" if wp.get_cuda_device_count() else "cpu")
    for config in args.configs:
        parse_config(config)
    machine = machine_info(args.device)
    out = Path(args.out) if args.out else ROOT / "bench" / "results" / card_folder(machine.get("gpu")) / "trajectory"
    out.mkdir(parents=True, exist_ok=True)
    partial = out / "trajectory.partial.json"
    result = run(args, machine, checkpoint=lambda rows: partial.write_text(json.dumps({"machine": machine, "rows": rows}, indent=1) + "\n"))
    partial.unlink(missing_ok=True)
    (out / "trajectory.json").write_text(json.dumps(result, indent=1) + "\n")
    plot(result, out / "trajectory.png")
    failures = [r for r in result["rows"] if r.get("gate") and not r["gate"]["passed"]]
    log(f"{len(result['rows'])} rows, {len(failures)} gate failures; wrote {out / 'trajectory.json'} and {out / 'trajectory.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
