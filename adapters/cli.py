"""The ``newton-branch`` command line.

``newton-branch plan [ROBOT] [--floating] --order tree|dense|frames [--time chrono|cyclic]
[--frames T] [--json]`` prints the plan report of the paper's IK problem on a robot file (URDF or
MJCF; default: Newton's bundled ``quadruped.urdf``). With ``--frames T`` the problem is trajectory
IK (per-frame reach residuals plus a velocity smoothness residual between neighbouring frames).
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="newton-branch", description="Generated kernels for the structured solves of robotics (BRANCH).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("plan", help="print the elimination plan report for a robot's IK problem",
                       description="Plan the paper's IK problem on a robot and print its report (Table II): fronts, classes, "
                                   "depth, separators, fill, storage and flops, before any kernel exists.")
    p.add_argument("robot", nargs="?", default=None, metavar="ROBOT",
                   help="URDF or MJCF file, or a Newton bundled asset name (default: quadruped.urdf)")
    p.add_argument("--floating", action="store_true", help="give the root a free joint where the file has none")
    p.add_argument("--order", choices=("tree", "dense", "frames"), default="tree", help="elimination order (default: tree)")
    p.add_argument("--time", choices=("chrono", "cyclic"), default=None, help="frame order for --order frames (default: chrono)")
    p.add_argument("--frames", type=int, default=None, metavar="T", help="trajectory IK over T frames (T >= 2)")
    p.add_argument("--instances", type=int, default=1, metavar="B", help="batch size B (storage totals scale with it)")
    p.add_argument("--ee", action="append", default=None, metavar="LINK",
                   help="end-effector link (repeatable; default: every leaf of the body tree)")
    p.add_argument("--memory-budget", default=None, metavar="BYTES", help="refuse plans whose storage for all instances exceeds this (e.g. '2 GiB')")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    return parser


def _plan(args) -> int:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import newton_branch as br

    from .problems import ik_problem
    from .robots import load_robot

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
    ik = ik_problem(robot, instances=args.instances, frames=args.frames, end_effectors=args.ee)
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


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "plan":
            return _plan(args)
    except (ValueError, NotImplementedError, TypeError, IndexError) as exc:
        print(f"newton-branch {args.command}: error: {exc}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":
    sys.exit(main())
