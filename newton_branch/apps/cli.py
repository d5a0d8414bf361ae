"""The ``newton-branch`` command line (docs/cli.md: every command, its options and its output).

``plan`` prints the plan report of the paper's IK problem on a robot; ``ik`` solves batched multi-start IK
under the paper's protocol; ``traj`` solves waypoint-tracking trajectories; ``tune`` times the
configurations and records each cell's winner in the tuning cache that ``"auto"`` reads; ``run`` solves one
scene (docs/scenes.md) and ``regress`` every scene with branch and native under the matched-accuracy gate.
Progress goes to stderr (``apps/progress.py``), results to stdout; exit status 2 is an input error (nothing
written), reported as one line ``newton-branch COMMAND: error: ...`` before any work starts: the robot, its
``--ee`` links (read from the file's text), the solver name and the files are checked before Newton is imported
(well under a second), ``--device`` against this machine's Warp devices, ``--plot`` against matplotlib;
``regress`` exits 1 after its table when a gate fails. ``--verbose`` shows Warp's own lines (init banner,
per-module load lines). ``--compare native`` (``ik``, ``traj``) adds native's time, the ratio and the gate
(``apps/compare.py``). A robot file without its meshes is one ``note:`` line (``robots.MissingMeshWarning``).
Parsers and runs: ``cli_ik``, ``cli_traj``, ``cli_scenes`` (``run``, ``regress``), here ``plan`` and ``tune``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

from newton_branch.tuning.configs import ORDERS, TIMES  # pure Python too

from . import (
    cli_ik,
    cli_scenes,
    cli_traj,  # pure Python too
)
from .cli_common import (
    COLD_NOTE,
    EE_HELP,
    FLOATING_HELP,
    ROBOT_HELP,
    TUNING_CACHE_HELP,
    device_of,
    robot_of,
    warp_setup,
)
from .progress import Progress  # pure Python too


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="newton-branch", description="Generated kernels for the structured solves of robotics (BRANCH).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("plan", help="print the elimination plan report for a robot's IK problem",
                       description="Plan the paper's IK problem on a robot and print its report (Table II): fronts, classes, "
                                   "depth, separators, fill, storage and flops, before any kernel exists.")
    p.add_argument("robot", nargs="?", default=None, metavar="ROBOT", help=ROBOT_HELP)
    p.add_argument("--floating", action=argparse.BooleanOptionalAction, default=None, help=FLOATING_HELP)
    p.add_argument("--order", choices=(*ORDERS, "frames"), default="tree", help="elimination order (default: tree)")
    p.add_argument("--time", choices=TIMES, default=None, help="frame order for --order frames (default: chrono)")
    p.add_argument("--frames", type=int, default=None, metavar="T", help="trajectory IK over T frames (T >= 2)")
    p.add_argument("--instances", type=int, default=1, metavar="B", help="batch size B (storage totals scale with it)")
    p.add_argument("--ee", action="append", default=None, metavar="LINK",
                   help="end-effector link (repeatable; default: every leaf of the body tree)")
    p.add_argument("--memory-budget", default=None, metavar="BYTES", help="refuse plans whose storage for all instances exceeds this (e.g. '2 GiB')")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    cli_ik.add_parser(sub)
    cli_traj.add_parser(sub)
    _tune_parser(sub)
    cli_scenes.add_parsers(sub)
    for command in sub.choices.values():
        command.add_argument("--verbose", action="store_true",
                             help="show Warp's own lines too (its init banner and one 'Module ... load' line per kernel module)")
    return parser


def _tune_parser(sub) -> None:
    p = sub.add_parser(
        "tune", help="time every configuration of a robot's IK per batch size and record the winners in the tuning cache",
        description="For each batch size: solve the 'ik' command's problem with native (the reference), then each candidate "
                    "configuration (plan x schedule x specialise x block size; pruned by the plan report and compile time, "
                    "ranked by the cost model) under the benchmark protocol, gate each against native, and record the fastest "
                    "that passes in the tuning cache (keyed by the problem's structure, rows, device, driver and versions). "
                    "order='auto' / schedule='auto' then use it. Stops at --budget.")
    p.add_argument("robot", nargs="?", default=None, metavar="ROBOT", help=ROBOT_HELP)
    p.add_argument("--floating", action=argparse.BooleanOptionalAction, default=None, help=FLOATING_HELP)
    p.add_argument("--ee", action="append", default=None, metavar="LINK", help=EE_HELP)
    p.add_argument("--batch", type=int, nargs="+", default=None, metavar="B", help="batch sizes to tune, one cell each (required unless --import/--export)")
    p.add_argument("--frames", type=int, nargs="+", default=None, metavar="T", help="trajectory horizons: tune the 'traj' task per batch and horizon (candidates TIME/SCHEDULE[@BLOCK_DIM])")
    p.add_argument("--device", default=None, help="Warp device (default: cuda:0 when present, else cpu)")
    p.add_argument("--budget", type=float, default=None, metavar="SECONDS", help="stop after this many seconds (each batch an equal share)")
    p.add_argument("--candidates", nargs="+", default=None, metavar="NAME",
                   help="configurations to time, e.g. tree/serial+specialize dense/levels tree/fused+specialize@128 (default: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of the targets and the start sampler (default 0)")
    p.add_argument("--cache", default=None, metavar="FILE", help=f"tuning cache file ({TUNING_CACHE_HELP})")
    p.add_argument("--export", default=None, metavar="FILE", help="write this robot's entries on this device to FILE (a file per robot and card)")
    p.add_argument("--import", dest="import_file", default=None, metavar="FILE", help="add the entries of FILE (an exported cache) to the cache")
    p.add_argument("--json", action="store_true", help="print the full record as JSON")


def _plan(args) -> int:
    robot_of(args)
    warp_setup(args)
    import newton_branch as br
    from newton_branch.apps.robots import load_robot

    from .problems import ik_problem

    if args.order == "frames" and args.frames is None:
        raise ValueError("--order frames needs a horizon: add --frames T (T >= 2)")
    if args.time is not None and args.order != "frames":
        raise ValueError(f"--time {args.time} applies to --order frames only")
    if args.frames is not None and args.frames < 2:
        raise ValueError(f"--frames must be at least 2, got {args.frames}")
    if args.instances < 1:
        raise ValueError(f"--instances must be at least 1, got {args.instances}")
    loaded = load_robot(args.robot, floating=args.floating)
    robot = loaded.articulation
    ik = ik_problem(robot, instances=args.instances, frames=args.frames, end_effectors=args.ee or loaded.source.end_effectors)
    if args.order == "tree":
        order = br.order.tree(ik.u)
    elif args.order == "dense":
        order = br.order.dense(ik.u)
    else:
        order = br.order.frames(ik.u, time=args.time or "chrono")
    t0 = time.perf_counter()
    plan = br.plan(ik.problem, order, memory_budget=args.memory_budget)
    report = plan.report()
    planning_ms = (time.perf_counter() - t0) * 1e3
    free = [robot.short_name(b) for b in robot.free_roots]
    info = {
        "robot": loaded.path,
        "bodies": robot.n_bodies,
        "dofs": robot.n_dofs,
        "free_roots": free,
        "problem": "trajectory IK" if args.frames else "single-frame IK",
        "frames": args.frames or 1,
        "end_effectors": [robot.short_name(b) for b in ik.end_effectors],
        "planning_ms": round(planning_ms, 3),
    }
    if args.json:
        print(json.dumps({**report.as_dict(), **info}, indent=2))
        return 0
    root = f"free root {', '.join(free)}" if free else "fixed root"
    print(f"robot     {loaded.path}")
    print(f"          {robot.n_bodies} bodies, {robot.n_dofs} dofs, {root}")
    horizon = f", {args.frames} frames" if args.frames else ""
    print(f"problem   {info['problem']}{horizon}, {args.instances} instance(s); end-effectors: {', '.join(info['end_effectors'])}")
    print(f"planned   in {planning_ms:.1f} ms\n")
    print(report)
    return 0


def _tune(args) -> int:
    warp_setup(args)
    from newton_branch.tuning import cache as tuning

    from .tune import format_record, tune

    log = Progress()
    if args.batch is None and not (args.import_file or args.export):
        raise ValueError("tune: give --batch B [B ...] (or --import FILE / --export FILE alone)")
    if args.batch is not None:
        robot_of(args)
    args.device = device_of(args)
    cache = tuning.TuningCache(args.cache)
    if args.import_file:
        added = cache.merge_file(args.import_file)
        cache.save()
        log(f"imported {added} entr{'y' if added == 1 else 'ies'} from {args.import_file} into {cache.path}")
    record = None
    if args.batch is not None:
        log(f"starting ({COLD_NOTE})")
        record = tune(args.robot, args.batch, frames=args.frames, floating=args.floating, end_effectors=args.ee, device=args.device,
                      budget=args.budget, candidates=args.candidates, cache=cache, seed=args.seed, log=log)
    if args.export:
        from .scene_common import resolve_robot
        from .scenes import default_device

        robot = resolve_robot(args.robot).name
        name = tuning.device_identity(args.device or default_device())["device_name"]
        n = cache.export(args.export, robot=robot, device_name=name)
        log(f"exported {n} entr{'y' if n == 1 else 'ies'} of {robot} on {name} to {args.export}")
    if record is not None:
        print(json.dumps(record, indent=2) if args.json else format_record(record))
    return 0


COMMANDS = {"plan": _plan, "ik": cli_ik.run, "traj": cli_traj.run, "tune": _tune, "run": cli_scenes.run, "regress": cli_scenes.regress}


def _one_line_notes(command: str):
    """``warnings.showwarning`` that prints a ``robots.MissingMeshWarning`` as one line
    ``newton-branch COMMAND: note: ...`` and every other warning as Python does."""
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        from .robots import MissingMeshWarning

        if issubclass(category, MissingMeshWarning):
            print(f"newton-branch {command}: note: {message}", file=sys.stderr, flush=True)
        else:
            shown(message, category, filename, lineno, file, line)

    return show


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    shown = warnings.showwarning
    warnings.showwarning = _one_line_notes(args.command)
    try:
        return COMMANDS[args.command](args)
    except (ValueError, NotImplementedError, TypeError, IndexError) as exc:
        notes = "".join(f" ({n})" for n in getattr(exc, "__notes__", ()))  # the detail of an error worded as Newton's
        print(f"newton-branch {args.command}: error: {exc}{notes}", file=sys.stderr)
        return 2
    finally:
        warnings.showwarning = shown


if __name__ == "__main__":
    sys.exit(main())
