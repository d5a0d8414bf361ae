"""Trajectory IK benchmark (paper Fig. 3 T >= 8 rows, Fig. 5 h-n): native ``TrajectoryIKDense`` against
``TrajectoryIKBranch`` under every (time, schedule, block size) on the waypoint-tracking task.

Per robot (a shipped name, ``NAME:fixed`` with its root welded, or a file), problems B and frames T: the task
of ``newton_branch/apps/trajectories.py`` timed under the protocol of docs/design.md, every branch row gated
against the cell's native row (final costs within 0.2%, the linear-solve gate of its last iteration); a cell
over the device's free memory is recorded as out of memory before anything compiles. ``--pyroki`` adds PyRoki
+ jaxls rows at B = 1 (``bench/pyroki_baseline.py``). bench/README.md ("trajectory.py") has it in full.

    python bench/trajectory.py [--robots ur10 fr3 g1:fixed ...] [--problems 1 16 64 256] [--frames 8 32 128 512 2048]
                               [--configs cyclic/fused@64 ...] [--pyroki [cg dense ...]] [--device D] [--time-limit S] [--out DIR]

Writes ``DIR/trajectory.json`` (machine, versions, every row; ``trajectory.partial.json`` after every cell) and
``DIR/trajectory.png`` (ms per solve against T at the smallest B, one panel per robot).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import (
    RESULTS,
    card_folder,
    kernel_profile,
    latest_rows,
    log,
    machine_info,
    profile_line,
    pyplot,
    read_parts,
    require_one_machine,
    save_figure,
    write_json,
)
from newton_branch.tuning.trajectory import candidates as trajectory_candidates
from newton_branch.verify import trajectory as verify_trajectory

ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")
PROBLEMS = (1, 16, 64, 256)
FRAMES = (8, 32, 128, 512, 2048)
CONFIGS = tuple(trajectory_candidates(cuda=True))  # the paper's 8: chrono|cyclic x fused|cooperative x block 64|128


def parse_config(name: str) -> dict:
    """``"cyclic/fused@64"`` as ``TrajectoryIKBranch`` keywords (``tuning.trajectory.parse_configuration``)."""
    from newton_branch.tuning.trajectory import parse_configuration

    try:
        return parse_configuration(name)
    except ValueError as exc:
        raise ValueError(f"--configs: {exc}") from None


def robot_spec(spec: str) -> tuple[str, bool | None]:
    """``"g1:fixed"`` as ``("g1", False)`` (root welded to the world); ``"g1"`` as ``("g1", None)`` (the
    robot's default root)."""
    name, _, suffix = spec.partition(":")
    if suffix not in ("", "fixed"):
        raise ValueError(f"--robots {spec!r}: the only suffix is ':fixed' (root welded to the world)")
    return name, (False if suffix else None)


def task_of(spec: str, frames: int, problems: int, seed: int = 0, iterations: int = 32):
    """The cell's ``TrajectoryTask`` (native solver) for robot ``spec`` (``robot_spec``)."""
    from newton_branch.apps import trajectories
    from newton_branch.apps.scene_common import resolve_robot

    name, floating = robot_spec(spec)
    return trajectories.TrajectoryTask(robot=resolve_robot(name), frames=frames, problems=problems, seed=seed,
                                       iterations=iterations, solver="native", floating=floating)


def run_row(prep, solver: str, options: dict, native_costs=None, keep: list | None = None, profile: bool = False) -> dict:
    """One timed solve of ``prep`` with the registry's ``solver``; its row (gated when ``native_costs``).
    ``keep``, if given, receives the ``TrajectoryResult``; ``profile`` (CUDA) adds ``profile_solve``'s."""
    import warp as wp

    from newton_branch.apps import trajectories

    prep = prep.with_solver(solver, {"compile": "wait", **options} if solver == "branch" else options)  # its own compile timed
    try:
        result = trajectories.solve(prep)
    except ValueError as exc:
        if "memory budget" in str(exc):
            return {"status": "out_of_memory", "reason": str(exc)}
        raise
    if keep is not None:
        keep.append(result)
    s = trajectories.summary(result)
    row = {"status": "ok", "ms": result.timing.median_ms, "times_ms": list(result.timing.ms), "timing": result.timing.describe(),
           "costs": result.costs.tolist(), "position_error": s["position_error"], "kb": s["kb"], "block_width": s["block_width"],
           "construct_seconds": result.construct_seconds, "first_call_seconds": result.first_call_seconds,
           "linear_gate": verify_trajectory.of_solver(result.solver)}
    for k in ("plan", "workspace_bytes", "compile_seconds", "modules_compiled"):
        if k in s:
            row[k] = s[k]
    if native_costs is not None:
        row["gate"] = verify_trajectory.gate_verdict(result.costs, native_costs, result.solver)
    if profile and wp.get_device(result.device).is_cuda:
        row["profile"] = profile_solve(result)
        log(f"  profile: {profile_line(row['profile'])}")
    return row


def profile_solve(result) -> dict:
    """``--profile``: GPU time per kernel of one more eager solve of ``result``'s solver from the cell's
    start (``bench.common.kernel_profile``)."""
    import warp as wp

    solver, prep = result.solver, result.prep
    q_in = wp.array(prep.start, dtype=wp.float32, device=result.device)
    out = wp.zeros_like(q_in)
    return kernel_profile(lambda: solver.step(q_in, out, iterations=prep.task.iterations), result.device, top=16)


def run(args, machine: dict, checkpoint=None) -> dict:
    """Every row of the sweep on ``machine`` (``machine_info``); ``checkpoint(rows)``, if given, after every cell (a GPU machine can be
    taken back mid-run: what was measured stays on disk)."""
    from newton_branch.apps import trajectories

    t_start = time.perf_counter()
    rows, stopped = [], None
    for robot in args.robots:
        for B in args.problems:
            for T in args.frames:
                if args.time_limit and time.perf_counter() - t_start > args.time_limit:
                    stopped = f"time limit {args.time_limit} s reached before {robot} B={B} T={T}"
                    break
                prep = trajectories.prepare(task_of(robot, T, B, args.seed, args.iterations), args.device)
                cell = {"robot": robot, "B": B, "T": T}
                kept = []
                native = run_row(prep, "native", {}, keep=kept, profile=getattr(args, "profile", False))
                rows.append({**cell, "config": "native", **native})
                log(f"{robot:9s} B={B:<4d} T={T:<5d} native        {native.get('ms', float('nan')):9.3f} ms  {native['status']}")
                ref = np.asarray(native["costs"]) if native["status"] == "ok" else None
                if B == 1 and getattr(args, "pyroki", None) and kept:
                    for linear in args.pyroki:
                        row = pyroki_row(prep, linear, kept[0])
                        rows.append({**cell, "config": f"pyroki/{linear}", **row})
                        log(f"{robot:9s} B={B:<4d} T={T:<5d} {'pyroki/' + linear:13s} {row.get('ms', float('nan')):9.3f} ms  {row['status']} "
                            f"{_verdict(row)}")
                for config in args.configs:
                    row = run_row(prep, "branch", parse_config(config), ref, profile=getattr(args, "profile", False))
                    rows.append({**cell, "config": config, **row})
                    log(f"{robot:9s} B={B:<4d} T={T:<5d} {config:13s} {row.get('ms', float('nan')):9.3f} ms  {row['status']} {_verdict(row)}")
                if checkpoint:
                    checkpoint(rows)
            if stopped:
                break
        if stopped:
            break
    return {"benchmark": "trajectory", "machine": machine, "protocol": {
        "iterations": args.iterations, "warm": 3, "timed": trajectories.TIMED, "task": trajectories.__doc__.split("\n\n")[1].strip(),
        "cost_gate": verify_trajectory.COST_GATE,
        "linear_gate": {"relative_residual": verify_trajectory.RESIDUAL_TOL, "step_error": verify_trajectory.STEP_TOL}},
        **({"pyroki": pyroki_info()} if getattr(args, "pyroki", None) else {}),
        "robots": list(args.robots), "problems": list(args.problems), "frames": list(args.frames), "configs": list(args.configs),
        "rows": rows, "winners": winners(rows), "stopped": stopped}


def _verdict(row: dict) -> str:
    if "gate" not in row:
        return ""
    return "gate ok" if row["gate"]["passed"] else f"GATE FAIL {row['gate']}"


def pyroki_row(prep, linear: str, native) -> dict:
    """The PyRoki + jaxls row of a B = 1 cell (``bench/pyroki_baseline.py``), gated against ``native``
    (its ``TrajectoryResult``): the final trajectory's cost under the native solver's ``compute_costs``
    and the linear-solve gate of jaxls' step at the final iterate. ``cg_default`` is reported ungated."""
    import warp as wp

    from bench import pyroki_baseline as pb

    try:
        res = pb.solve(prep, linear)
    except MemoryError as exc:
        return {"status": "out_of_memory", "reason": str(exc)}
    q = wp.array(res.joint_q, dtype=wp.float32, device=native.solver.device)
    costs = native.solver.compute_costs(q).numpy().copy()
    row = {"status": "ok", "ms": res.timing.median_ms, "times_ms": list(res.timing.ms),
           "timing": f"{res.timing.mode}, median of {len(res.timing.ms)} after {res.timing.warm} warm", "jit_seconds": res.jit_seconds, "iterations": res.iterations, "costs": costs.tolist(),
           "jaxls_final_cost": res.cost_history[min(res.iterations, len(res.cost_history) - 1)],
           "linear_gate": res.linear_gate, "linear_solver": linear}
    verdict = verify_trajectory.gate_verdict(costs, native.costs, linear=res.linear_gate)
    row["gate" if linear != "cg_default" else "gate_ungated"] = verdict
    return row


def pyroki_info() -> dict:
    import jax

    from bench import pyroki_baseline as pb
    from newton_branch.apps import timing, trajectories

    return {"pyroki_commit": pb.PYROKI_COMMIT, "jaxls_commit": pb.JAXLS_COMMIT, "jax": jax.__version__,
            "jax_devices": [str(d) for d in jax.devices()],
            "timing": f"host clock around block_until_ready, {timing.WARM} warm, {trajectories.TIMED} timed"}


def winners(rows) -> dict:
    """Per cell ``robot/B/T``: the fastest gate-passing branch row, native's time and the ratio."""
    out = {}
    for key in sorted({(r["robot"], r["B"], r["T"]) for r in rows}):
        cell = [r for r in rows if (r["robot"], r["B"], r["T"]) == key]
        native = next((r for r in cell if r["config"] == "native" and r["status"] == "ok"), None)
        passing = [r for r in cell if r["config"] != "native" and not r["config"].startswith("pyroki/") and r["status"] == "ok"
                   and r.get("gate", {}).get("passed")]
        best = min(passing, key=lambda r: r["ms"]) if passing else None
        entry = {"config": best["config"] if best else None, "branch_ms": best["ms"] if best else None,
                 "native_ms": native["ms"] if native else None,
                 "native_over_branch": native["ms"] / best["ms"] if best and native else None}
        pyroki = [r for r in cell if r["config"].startswith("pyroki/") and r["status"] == "ok" and r.get("gate", {}).get("passed")]
        if pyroki:
            fastest = min(pyroki, key=lambda r: r["ms"])
            entry.update({"pyroki_config": fastest["config"], "pyroki_ms": fastest["ms"],
                          "pyroki_over_branch": fastest["ms"] / best["ms"] if best else None})
        out["/".join(map(str, key))] = entry
    return out


def plot(result: dict, path: Path) -> None:
    plt = pyplot()
    robots = result["robots"]
    B = min(result["problems"])
    fig, axes = plt.subplots(1, len(robots), figsize=(4 * len(robots), 3.5), squeeze=False)
    for ax, robot in zip(axes[0], robots):
        rows = [r for r in result["rows"] if r["robot"] == robot and r["B"] == B and r["status"] == "ok"]
        extra = sorted({r["config"] for r in rows if r["config"].startswith("pyroki/")})
        for config in ["native", *result["configs"], *extra]:
            pts = sorted((r["T"], r["ms"]) for r in rows if r["config"] == config)
            if pts:
                style = {"lw": 2.0, "color": "black"} if config == "native" else (
                    {"lw": 2.0, "ls": "--"} if config.startswith("pyroki/") else {"lw": 0.8, "alpha": 0.6})
                ax.plot(*zip(*pts), marker="o", ms=3, label=config, **style)
        best = sorted((int(k.split("/")[-1]), w["branch_ms"]) for k, w in result["winners"].items()
                      if k.startswith(f"{robot}/{B}/") and w["branch_ms"])
        if best:
            ax.plot(*zip(*best), marker="s", lw=2.5, color="tab:red", label="branch, best per T")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_title(f"{robot}, B = {B}")
        ax.set_xlabel("frames T")
        ax.set_ylabel("ms per 32-iteration solve")
    axes[0][0].legend(fontsize=6)
    fig.suptitle(f"trajectory IK on {result['machine'].get('gpu') or result['machine'].get('device')}")
    save_figure(fig, path, dpi=110)


def merge(paths, out: Path | None) -> int:
    """``--merge``: one result of the rows of several runs on one machine (the sweep is split into calls of
    a few minutes); a cell measured twice keeps the later file's rows."""
    parts = read_parts(paths)
    require_one_machine(parts)
    rows = list(latest_rows(parts, key=lambda r: (r["robot"], r["B"], r["T"], r["config"])).values())
    first = next((d for d in parts if "protocol" in d), parts[0])
    result = {**first, "machine": parts[-1]["machine"], "rows": rows, "winners": winners(rows), "merged_from": [str(f) for f in paths],
              "robots": list(dict.fromkeys(r["robot"] for r in rows)), "problems": sorted({r["B"] for r in rows}),
              "frames": sorted({r["T"] for r in rows}),
              "configs": [c for c in CONFIGS if any(r["config"] == c for r in rows)],
              "stopped": [d.get("stopped") for d in parts if d.get("stopped")] or None}
    pyroki = next((d["pyroki"] for d in reversed(parts) if d.get("pyroki")), None)
    if pyroki:
        result["pyroki"] = pyroki
    out = out or Path(paths[0]).parent
    write_json(out / "trajectory.json", result)
    plot(result, out / "trajectory.png")
    log(f"{len(rows)} rows from {len(paths)} files -> {out / 'trajectory.json'}")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robots", nargs="+", default=list(ROBOTS))
    p.add_argument("--problems", nargs="+", type=int, default=list(PROBLEMS))
    p.add_argument("--frames", nargs="+", type=int, default=list(FRAMES))
    p.add_argument("--configs", nargs="*", default=list(CONFIGS), help="branch configurations (none: native and PyRoki rows only)")
    p.add_argument("--pyroki", nargs="*", default=None, metavar="LINEAR",
                   help="add PyRoki + jaxls rows at B = 1 with these linear solvers (cg, cg_default, dense; none given: cg)")
    p.add_argument("--profile", action="store_true", help="CUDA: add each row's GPU time per kernel of one solve")
    p.add_argument("--iterations", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default=None)
    p.add_argument("--time-limit", type=float, default=None, metavar="S", help="start no new cell after S seconds (recorded)")
    p.add_argument("--out", default=None, metavar="DIR")
    p.add_argument("--merge", nargs="+", default=None, metavar="JSON",
                   help="instead of running: join the rows of these trajectory.json / trajectory.partial.json files (one machine) "
                        "into DIR/trajectory.json and its plot")
    args = p.parse_args(argv)
    if args.merge:
        return merge(args.merge, Path(args.out) if args.out else None)
    for spec in args.robots:
        try:
            robot_spec(spec)
        except ValueError as exc:
            p.error(str(exc))
    if args.pyroki is not None:
        import os

        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # Warp and jax share the GPU
        from bench import pyroki_baseline as pb

        args.pyroki = args.pyroki or ["cg"]
        bad = [s for s in args.pyroki if s not in pb.LINEAR_SOLVERS]
        if bad:
            p.error(f"--pyroki {bad}: linear solvers are {', '.join(pb.LINEAR_SOLVERS)}")
        if pb.missing():
            p.error(f"--pyroki: {pb.missing()}")
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    args.device = args.device or ("cuda:0" if wp.get_cuda_device_count() else "cpu")
    for config in args.configs:
        parse_config(config)
    machine = machine_info(args.device)
    out = Path(args.out) if args.out else RESULTS / card_folder(machine.get("gpu")) / "trajectory"
    partial = out / "trajectory.partial.json"
    result = run(args, machine, checkpoint=lambda rows: write_json(partial, {"machine": machine, "rows": rows}))
    partial.unlink(missing_ok=True)
    write_json(out / "trajectory.json", result)
    plot(result, out / "trajectory.png")
    failures = [r for r in result["rows"] if r.get("gate") and not r["gate"]["passed"]]
    log(f"{len(result['rows'])} rows, {len(failures)} gate failures; wrote {out / 'trajectory.json'} and {out / 'trajectory.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
