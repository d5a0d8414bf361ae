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
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

from newton_branch import (
    schedule as schedule_kinds,  # pure Python: no Warp import before the help text
)
from newton_branch.tuning.configs import AUTO, ORDERS, TIMES  # pure Python too

from . import compare  # pure Python too
from .compare import CHOICES as COMPARE_CHOICES
from .progress import Progress, count_modules, describe_cache, plural  # pure Python too

COMPILE_HELP = ("branch: 'background' (default) solves at once on a configuration ready in seconds while the chosen one compiles "
                "in another process, then times the chosen one; 'wait' compiles the chosen one first")

ROBOT_HELP = ("a shipped robot (ur10, fr3, allegro, anymal, g1, g1_mjcf, g1_hands, g1_hands_mjcf, h1), a URDF or MJCF file, "
              "or a Newton bundled asset name (default: quadruped.urdf)")
FLOATING_HELP = "give the root a free joint where the file has none (default: a shipped robot's own, e.g. on for g1)"
EE_HELP = "end-effector link (repeatable; default: the leaf links; a wrong name is refused with the list of links)"
COMPARE_HELP = ("also solve with Newton's native solver, timed the same way in this process: the summary adds native's time, "
                "ours / native, both success rates and the matched-accuracy gate (JSON: native_ms, ratio_to_native, native_success)")
TUNING_CACHE_HELP = "default $NEWTON_BRANCH_TUNING or ~/.cache/newton_branch/tuning.json"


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
    _ik_parser(sub)
    _traj_parser(sub)
    _tune_parser(sub)
    _run_parsers(sub)
    for command in sub.choices.values():
        command.add_argument("--verbose", action="store_true",
                             help="show Warp's own lines too (its init banner and one 'Module ... load' line per kernel module)")
    return parser


IK_DEFAULT_BATCH = 64
JSON_KEYS_HELP = (
    "JSON keys: scene, scene_file, robot, robot_name, floating, dofs, end_effectors, locked_joints, targets, seed, scale, batch, starts, iterations, solver, plan, schedule, device, device_name, "
    "position_error_{median,p95,max} [m], rotation_error_{median,p95,max} [rad], position_rms, rotation_rms, "
    "limit_violation_max, success_rate (1 mm and 0.01 rad), cost_total, time_per_solve_s, solve_times_s, timing, "
    "compile_seconds, first_solve_seconds, modules_compiled, kernel_cache, warp_modules (compiled, loaded), branch_compile, plan_report, "
    "versions, date; first_solve_s (from the command's start), configurations {first, final}, background_compile_s; with --compare "
    "native: native_ms, ratio_to_native (ours / native), native_success, compare."
)


def _ik_parser(sub) -> None:
    p = sub.add_parser(
        "ik", help="batched multi-start IK with the paper's protocol, with a summary of accuracy and time",
        description="Solve B IK problems with the paper's protocol (17 starts: the nominal pose + 16 uniform within the joint "
                    "limits; 24 Levenberg-Marquardt iterations; best start by cost) and print position and rotation errors, "
                    "joint-limit violation, success rate and time per solve. Targets default to forward kinematics of the "
                    "nominal pose perturbed uniformly by +-scale per joint. Runs on CUDA when present, else on the CPU. "
                    "The first run compiles Warp kernels (minutes cold); Warp's kernel cache makes later runs fast.",
        epilog=JSON_KEYS_HELP)
    p.add_argument("robot", nargs="?", default=None, metavar="ROBOT", help=ROBOT_HELP)
    p.add_argument("--batch", type=int, default=None, metavar="B",
                   help=f"problems solved together (default {IK_DEFAULT_BATCH}; with --targets FILE, every row of the file)")
    p.add_argument("--ee", action="append", default=None, metavar="LINK", help=EE_HELP)
    p.add_argument("--targets", default="perturbed", metavar="perturbed|FILE.npz",
                   help="'perturbed' (FK of a perturbed nominal pose) or a .npz with positions (n,E,3), optional rotations "
                        "(n,E,4) and links (E,)")
    p.add_argument("--seed", type=int, default=0, help="seed of the target perturbation and the start sampler (default 0)")
    p.add_argument("--scale", type=float, default=0.5, metavar="S", help="perturbation half-width per joint [rad or m] (default 0.5)")
    p.add_argument("--position-only", action="store_true", help="perturbed targets without rotations")
    p.add_argument("--solver", default="branch", metavar="NAME", help="IK solver from the registry: branch (default), native, ...")
    p.add_argument("--jacobian-mode", choices=("analytic", "autodiff", "mixed"), default=None,
                   help="IKSolver's jacobian_mode (default analytic; branch: the same iterates in every mode, its rows are exact)")
    p.add_argument("--order", choices=(*ORDERS, AUTO), default=None,
                   help="branch: elimination plan (default auto: the tuned winner, else the cost model's pick; see 'tune')")
    p.add_argument("--schedule", choices=(*schedule_kinds.KINDS, AUTO), default=None,
                   help="branch: GPU schedule (default auto: the tuned winner for the nearest tuned batch, else the cost model's pick)")
    p.add_argument("--specialize", action=argparse.BooleanOptionalAction, default=None,
                   help="branch: plan-specialised kernels (serial, instance_blocks, cooperative, fused; chosen with the schedule under auto)")
    p.add_argument("--tuning-cache", default=None, metavar="FILE",
                   help=f"branch: the tuning cache auto reads ({TUNING_CACHE_HELP})")
    p.add_argument("--compile", choices=("wait", "background"), default=None, help=COMPILE_HELP)
    p.add_argument("--device", default=None, help="Warp device (default: cuda:0 when present, else cpu)")
    p.add_argument("--floating", action=argparse.BooleanOptionalAction, default=None, help=FLOATING_HELP)
    p.add_argument("--starts", type=int, default=17, metavar="K", help="starts per problem, IKSolver's n_seeds (default 17)")
    p.add_argument("--iterations", type=int, default=24, metavar="N", help="LM iterations per solve, step's iterations (default 24)")
    p.add_argument("--lock", action="append", default=None, metavar="JOINT", help="joint held at the nominal pose (repeatable)")
    p.add_argument("--posture-weight", type=float, default=None, metavar="W", help="posture objective towards the nominal pose")
    p.add_argument("--repeats", type=int, default=3, metavar="R", help="CPU: timed solves after warm-up (default 3)")
    p.add_argument("--out", default=None, metavar="FILE.npz", help="write the configurations there and the summary as JSON beside it")
    p.add_argument("--compare", choices=COMPARE_CHOICES, default=None, help=COMPARE_HELP)
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


def _traj_parser(sub) -> None:
    p = sub.add_parser(
        "traj", help="trajectory IK: track waypoint targets over T frames at 30 Hz, with a summary of tracking, smoothness and time",
        description="Solve B waypoint-tracking trajectories of T frames (paper Sec. IV-b): per problem the nominal pose and "
                    "W-1 perturbed poses as waypoints, interpolated to one configuration per frame, their forward kinematics "
                    "as targets; 32 Levenberg-Marquardt iterations over all frames from the nominal pose (frame 0 fixed), "
                    "under position, rotation, joint-limit, smoothness and joint-reference objectives. Prints tracking error "
                    "per frame, smoothness, limit violation and time per solve (the benchmark protocol).",
        epilog="JSON keys: robot, dofs, frames, problems, dt, waypoints, seed, scale, end_effectors, iterations, solver, time, "
               "schedule, configuration (source, configuration, why), device, device_name, kb, block_width, weights, position_error / rotation_error {median, p95, max}, "
               "position_error_per_frame_max, joint_velocity_rms, joint_velocity_max, joint_acceleration_rms, "
               "limit_violation_max, anchors, velocity_limits [{joint, limit, max, ratio, margin}], velocity_limit_ratio_max, "
               "joint_jerk_rms, anchor_error_max, gravity_torque {rms, max}, cost_mean, costs, time_per_solve_s, timing, "
               "construct_seconds, first_call_seconds, warp_modules_compiled, kernel_cache, warp_modules, plan, workspace_bytes, "
               "compile_seconds, versions, date; with --compare native: native_ms, ratio_to_native (ours / native), native_success, "
               "success_rate (frames within 1 mm and 0.01 rad), compare.")
    p.add_argument("robot", nargs="?", default=None, metavar="ROBOT", help=ROBOT_HELP)
    p.add_argument("--frames", type=int, required=True, metavar="T", help="frames per trajectory (>= 2), at 30 Hz")
    p.add_argument("--problems", type=int, default=1, metavar="B", help="trajectories solved together (default 1)")
    p.add_argument("--solver", default="branch", metavar="NAME", help="trajectory solver from the registry: branch (default), native, ...")
    p.add_argument("--time", choices=(*TIMES, AUTO), default=None, help="branch: frame elimination order (default auto)")
    p.add_argument("--schedule", choices=(*schedule_kinds.KINDS, AUTO), default=None, help="branch: GPU schedule (default auto: fused)")
    p.add_argument("--block-dim", type=int, default=None, metavar="N", help="branch: threads per block of the fused or cooperative schedule")
    p.add_argument("--tuning-cache", default=None, metavar="FILE",
                   help=f"branch: the tuning cache auto reads ('tune ROBOT --batch B --frames T'; {TUNING_CACHE_HELP})")
    p.add_argument("--compile", choices=("wait", "background"), default=None, help=COMPILE_HELP)
    p.add_argument("--ee", action="append", default=None, metavar="LINK", help=EE_HELP)
    p.add_argument("--floating", action=argparse.BooleanOptionalAction, default=None, help=FLOATING_HELP)
    p.add_argument("--waypoints", type=int, default=None, metavar="W",
                   help="waypoints per trajectory, the first the nominal pose (default: one per 18 frames, 2 to 6)")
    p.add_argument("--seed", type=int, default=0, help="seed of the waypoint perturbation (default 0)")
    p.add_argument("--scale", type=float, default=0.5, metavar="S", help="waypoint perturbation half-width per joint [rad or m] (default 0.5)")
    p.add_argument("--position-only", action="store_true", help="position targets only")
    p.add_argument("--iterations", type=int, default=32, metavar="N", help="LM iterations per solve (default 32)")
    p.add_argument("--acceleration-weight", type=float, default=None, metavar="W",
                   help="acceleration smoothness weight (default 0.0005; 0 on the velocity-only g1_hands and h1: 0 means velocity only)")
    p.add_argument("--velocity-weight", type=float, default=None, metavar="W",
                   help="velocity smoothness weight (default 0.05): it trades tracking for slower joints; smaller tracks closer")
    p.add_argument("--jerk", type=float, default=None, metavar="W", help="jerk smoothness weight (default 0: off; superblocks of 3 frames)")
    p.add_argument("--velocity-limit", type=float, default=None, metavar="W",
                   help="turn on the velocity-limit hinge W*max(0, |v| - limit) with weight W (default 0: off). W is a weight, not a "
                        "velocity: the limits are --max-velocity, else the robot file's joint velocity limits [rad/s or m/s]")
    p.add_argument("--max-velocity", default=None, metavar="V[,V...]",
                   help="the limits --velocity-limit uses [rad/s or m/s]: one for every joint, or one per dof (default: the robot file's)")
    p.add_argument("--anchor", action="append", type=int, default=None, metavar="FRAME",
                   help="pull FRAME to its waypoint-path configuration, a soft waypoint (repeatable; weight --anchor-weight)")
    p.add_argument("--anchor-weight", type=float, default=None, metavar="W", help="frame-anchor weight (default 1)")
    p.add_argument("--gravity-torque", type=float, default=None, metavar="W",
                   help="weight of the gravity torques that hold each frame's pose, squared (default 0: off; [1/(N m)])")
    p.add_argument("--device", default=None, help="Warp device (default: cuda:0 when present, else cpu)")
    p.add_argument("--out", default=None, metavar="FILE.npz", help="write the trajectories and targets there and the summary as JSON beside it")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="plot problem 0's joint curves and tracking error against time")
    p.add_argument("--compare", choices=COMPARE_CHOICES, default=None, help=COMPARE_HELP + "; success: frames within 1 mm and 0.01 rad")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")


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


def _run_parsers(sub) -> None:
    p = sub.add_parser("run", help="solve one scene file and write its configurations (.npz) and metrics (.json)",
                       description="Solve a scene (TOML; see scenes/ and docs/scenes.md) and write DIR/<name>.npz and "
                                   "DIR/<name>.json.", epilog=JSON_KEYS_HELP)
    p.add_argument("scene", metavar="SCENE", help="a scene file (.toml) or the name of a shipped scene (g1, ur10, quadruped, ...)")
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: ./results)")
    p.add_argument("--device", default=None, help="Warp device (default: cuda:0 when present, else cpu)")
    p.add_argument("--batch", type=int, default=None, metavar="B", help="override the scene's batch (e.g. larger on a GPU)")
    p.add_argument("--repeats", type=int, default=3, metavar="R", help="CPU: timed solves after warm-up (default 3)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    r = sub.add_parser("regress", help="solve every scene with branch and native; fail unless branch passes the matched-accuracy gate",
                       description="Solve each scene with the branch and the native solver (same targets and starts) and check "
                                   "branch against native with the matched-accuracy gate (docs/design.md in the repository): exit 1 with the table if "
                                   "any scene fails, 2 on an input error.")
    r.add_argument("scenes", nargs="*", default=None, metavar="SCENES",
                   help="scene files, shipped scene names or folders of *.toml (default: every shipped scene)")
    r.add_argument("--device", default=None, help="Warp device (default: cuda:0 when present, else cpu)")
    r.add_argument("--batch", type=int, default=None, metavar="B", help="override every scene's batch")
    r.add_argument("--json", action="store_true", help="print the rows as JSON instead of the table")


def _plan(args) -> int:
    _robot(args)
    _warp(args)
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


def _warp(args):
    """Warp, quiet (no per-module load lines, no init banner) unless ``--verbose``."""
    import warp as wp

    from newton_branch.runtime.warp_log import set_verbose

    set_verbose(getattr(args, "verbose", False))
    return wp


def _device(args) -> str | None:
    """``--device`` checked against this machine's Warp devices (``None``: the command's default)."""
    if args.device is None:
        return None
    from newton_branch.runtime.devices import check_device

    return str(check_device(args.device, "--device"))


def _check_positive(value, option: str) -> None:
    if value is not None and value < 1:
        raise ValueError(f"{option} must be at least 1, got {value}")


def _robot(args):
    """The robot ``args.robot`` names (``robots.resolve``) with its ``--ee`` links checked against the file's
    text (``robots.check_links``): both before Newton is imported, so a wrong name is refused at once."""
    from .robots import check_links
    from .scene_common import resolve_robot

    source = resolve_robot(args.robot)
    check_links(source, getattr(args, "ee", None), getattr(args, "floating", None))
    return source


def _check_solver(args, kind: str) -> None:
    """``--solver`` against the registry's solvers of ``kind``, and ``--compare native`` against it."""
    from newton_branch import registry

    names = registry.available(kind)
    if args.solver not in names:
        what = "trajectory solver" if kind == "trajectory" else "solver"
        raise ValueError(f"--solver: unknown {what} {args.solver!r}; available: {', '.join(names)}")
    if getattr(args, "compare", None) == args.solver:
        raise ValueError(f"--compare {args.compare} with --solver {args.solver}: the solver is the one compared with; "
                         f"drop one (e.g. --solver branch, the default)")


def _write_summary(s: dict, json_path) -> None:
    """The command's summary (with what the command added to the run's own) as the JSON beside ``--out``."""
    with open(json_path, "w") as f:
        f.write(json.dumps(s, indent=2) + "\n")


def _ik_scene(args, robot):
    _check_positive(args.batch, "--batch")
    _check_positive(args.starts, "--starts")
    _check_positive(args.iterations, "--iterations")
    _check_positive(args.repeats, "--repeats")
    options = {k: v for k, v in (("order", args.order), ("schedule", args.schedule), ("specialize", args.specialize),
                                 ("tuning_cache", args.tuning_cache), ("compile", args.compile)) if v is not None}
    if options and args.solver != "branch":
        raise ValueError(f"--{next(iter(options))} applies to --solver branch only")
    if args.jacobian_mode is not None:  # an IKSolver keyword: any solver
        options["jacobian_mode"] = args.jacobian_mode
    targets = args.targets
    if targets != "perturbed":
        if not targets.endswith(".npz"):
            raise ValueError(f"--targets {targets!r}: give 'perturbed' or a .npz file of poses")
        if not os.path.isfile(targets):
            raise ValueError(f"--targets {targets!r}: no such file")
    if args.out is not None and not args.out.endswith(".npz"):
        raise ValueError(f"--out {args.out!r}: give a .npz path (the JSON summary goes beside it)")
    _warp(args)
    from .scenes import Scene, read_targets  # Newton and the adapters: after every check above

    batch = args.batch if args.batch is not None else (None if targets != "perturbed" else IK_DEFAULT_BATCH)
    scene = Scene(name=robot.name, robot=robot.path, floating=robot.floating if args.floating is None else args.floating,
                  end_effectors=tuple(args.ee) if args.ee else robot.end_effectors, batch=batch, starts=args.starts, iterations=args.iterations,
                  solver=args.solver, solver_options=options, locked_joints=tuple(args.lock or ()), targets=targets, seed=args.seed,
                  scale=args.scale, rotations=not args.position_only, posture_weight=args.posture_weight)
    if targets != "perturbed":
        read_targets(scene)  # the file's own errors (shapes, NaN) before the command starts any work
    return scene


def _solve_scene(scene, device, repeats, log):
    """``(prepared, result, summary)`` of a single-frame IK scene; the summary's ``warp_modules`` counts the
    Warp modules loaded and compiled from loading the robot to the end of the timed solves."""
    from . import scenes

    t0 = time.perf_counter()
    with count_modules() as counted:
        log(f"loading {scenes.robot_name(scene.robot)} ({scene.robot}) on {device or scenes.default_device()}")
        prep = scenes.prepare(scene, device, log=log)
        log(f"targets ready in {time.perf_counter() - t0:.1f} s: {plural(prep.n, 'problem')}, end-effectors {', '.join(prep.links)}")
        result = scenes.solve(prep, repeats=repeats, log=log)
    s = result.summary()
    s["warp_modules"] = {"compiled": counted.compiled, "loaded": counted.loaded}
    return prep, result, s


def _fmt(v, scale=1.0):
    return "-" if v is None else f"{v * scale:.3g}"


def _print_summary(s: dict) -> None:
    plan = f" ({s['plan']} plan, {'plan-specialised ' if s.get('specialize') else ''}{s['schedule']} schedule)" if s["plan"] else ""
    print(f"robot       {s['robot_name']} ({s['dofs']} dofs{', floating' if s['floating'] else ''})")
    print(f"solver      {s['solver']}{plan} on {s['device']} ({s['device_name']})")
    conf = s.get("configuration")
    if conf:
        print(f"chosen by   {conf['source']}: {conf['why']}")
    print(f"problems    {s['batch']} x {s['starts']} starts, {s['iterations']} LM iterations; end-effectors {', '.join(s['end_effectors'])}")
    print(f"targets     {s['targets']}" + (f" nominal pose (seed {s['seed']}, scale {s['scale']:g})" if s["targets"] == "perturbed" else ""))
    print(f"{'':26}{'median':>10}{'p95':>10}{'max':>10}")
    print(f"{'position error [mm]':26}" + "".join(f"{_fmt(s['position_error_' + k], 1e3):>10}" for k in ("median", "p95", "max")))
    print(f"{'rotation error [mrad]':26}" + "".join(f"{_fmt(s['rotation_error_' + k], 1e3):>10}" for k in ("median", "p95", "max")))
    print(f"joint-limit violation     max {s['limit_violation_max']:.3g} [rad or m]")
    def solved(rate: float) -> str:
        return f"{rate:.1%} ({round(rate * s['batch'])}/{s['batch']})"

    native = f"; native {solved(s['native_success'])}" if "native_success" in s else ""
    print(f"success (1 mm, 0.01 rad)  {solved(s['success_rate'])}{native}")
    print(f"time per solve            {s['time_per_solve_s'] * 1e3:.4g} ms ({s['timing']})")
    if "compare" in s:
        print("\n".join(compare.describe(s)))
    print(f"compile                   {s['compile_seconds']:.1f} s, {_modules(s, s['modules_compiled'])}")
    first, final = (s.get("configurations") or {}).get("first"), (s.get("configurations") or {}).get("final")
    if first != final:
        print(f"first solve               {s['first_solve_s']:.1f} s after the start, on {first}; {final} compiled in the background "
              f"({s['background_compile_s'] or float('nan'):.1f} s) and was timed")


def _modules(s: dict, compiled: int) -> str:
    """What the summary ``s`` says about Warp's kernel cache: ``N of M Warp modules compiled`` where the
    command counted the modules (``warp_modules``), else the run's own count of compiled modules."""
    counted = s.get("warp_modules")
    return describe_cache(counted["compiled"], counted["loaded"]) if counted else describe_cache(compiled)


COLD_NOTE = ("a first run compiles Warp kernels: minutes on a CPU, and on CUDA up to about 5 minutes for a robot of 50 dofs "
             "(its plan-specialised kernel); Warp's kernel cache makes later runs fast")


def _ik(args) -> int:
    log, started = Progress(), time.time()  # first_solve_s counts from here, as the progress lines do
    robot = _robot(args)
    _check_solver(args, "ik")
    scene = _ik_scene(args, robot)
    from . import compiling, scenes

    device = _device(args)
    log(f"starting ({COLD_NOTE})")
    prep, result, s = _solve_scene(scene, device, args.repeats, log)
    s.update(compiling.record(result.solver_obj, result.first_solution_time - started))
    log(f"solved: {s['time_per_solve_s'] * 1e3:.4g} ms per solve")
    if args.compare:
        s.update(compare.ik(prep, result, args.repeats, log))
        log(f"compared: ours {s['time_per_solve_s'] * 1e3:.4g} ms, native {s['native_ms']:.4g} ms per solve")
    if args.out:
        npz, js = scenes.write(result, args.out)
        _write_summary(s, js)
        log(f"wrote {npz} and {js}")
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        _print_summary(s)
    return 0


def _traj(args) -> int:
    log = Progress()
    robot = _robot(args)
    _check_solver(args, "trajectory")
    _warp(args)
    from . import trajectories

    options = {k: v for k, v in (("time", args.time), ("schedule", args.schedule), ("tuning_cache", args.tuning_cache),
                                 ("compile", args.compile)) if v is not None}
    if args.block_dim is not None:
        options["schedule_options"] = {"block_dim": args.block_dim}
    if options and args.solver != "branch":
        raise ValueError(f"--{next(iter(options)).replace('_options', '').replace('_', '-')} applies to --solver branch only")
    for path, ext, option in ((args.out, ".npz", "--out"), (args.plot, ".png", "--plot")):
        if path is not None and not path.endswith(ext):
            raise ValueError(f"{option} {path!r}: give a {ext} path")
    if args.plot is not None:
        trajectories.require_matplotlib("--plot")  # before any work, not after the solve
    weights = {k: v for k, v in (("acceleration", args.acceleration_weight), ("velocity", args.velocity_weight), ("jerk", args.jerk),
                                 ("velocity_limit", args.velocity_limit), ("anchor", args.anchor_weight),
                                 ("gravity_torque", args.gravity_torque)) if v is not None}
    task = trajectories.TrajectoryTask(robot=robot, frames=args.frames, problems=args.problems, floating=args.floating,
                                       end_effectors=tuple(args.ee) if args.ee else None, waypoints=args.waypoints, seed=args.seed,
                                       scale=args.scale, rotations=not args.position_only, iterations=args.iterations, solver=args.solver,
                                       options=options, weights=weights, anchors=tuple(args.anchor or ()),
                                       velocity_limits=trajectories.parse_limits(args.max_velocity, "--max-velocity"))
    device = _device(args)
    log(f"starting ({COLD_NOTE})")
    prep, result, s = _solve_trajectory(task, device, log)
    log(f"solved: {s['time_per_solve_s'] * 1e3:.4g} ms per solve")
    if args.compare:
        s.update(compare.trajectory(prep, result, log))
        log(f"compared: ours {s['time_per_solve_s'] * 1e3:.4g} ms, native {s['native_ms']:.4g} ms per solve")
    if args.out:
        npz, js = trajectories.write(result, args.out)
        _write_summary(s, js)
        log(f"wrote {npz} and {js}")
    if args.plot:
        log(f"wrote {trajectories.plot(result, args.plot)}")
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        _print_traj_summary(s)
    return 0


def _solve_trajectory(task, device, log):
    """``(prepared, result, summary)`` of a trajectory task; ``warp_modules`` as ``_solve_scene``'s."""
    from . import trajectories

    with count_modules() as counted:
        prep = trajectories.prepare(task, device, log=log)
        result = trajectories.solve(prep, log=log)
    s = trajectories.summary(result)
    s["warp_modules"] = {"compiled": counted.compiled, "loaded": counted.loaded}
    return prep, result, s


def _print_traj_summary(s: dict) -> None:
    from . import trajectories

    conf = f" ({s['time']} frames, {s['schedule']} schedule)" if "time" in s else ""
    print(f"robot       {s['robot']} ({s['dofs']} dofs); end-effectors {', '.join(s['end_effectors'])}")
    print(f"solver      {s['solver']}{conf} on {s['device']} ({s['device_name']}); superblocks of {s['kb']} frames, width {s['block_width']}")
    if s.get("configuration"):
        print(f"chosen by   {s['configuration']['source']}: {s['configuration']['why']}")
    print(f"problems    {s['problems']} x {s['frames']} frames at {1 / s['dt']:.0f} Hz, {s['waypoints']} waypoints "
          f"(seed {s['seed']}, scale {s['scale']:g}); {s['iterations']} LM iterations")
    print(f"{'tracking, per frame':26}{'median':>10}{'p95':>10}{'max':>10}")
    print(f"{'position error [mm]':26}" + "".join(f"{s['position_error'][k] * 1e3:>10.3g}" for k in ("median", "p95", "max")))
    if s["rotation_error"]:
        print(f"{'rotation error [mrad]':26}" + "".join(f"{s['rotation_error'][k] * 1e3:>10.3g}" for k in ("median", "p95", "max")))
    print(f"{'tracking':26}{trajectories.tracking_note(s)}")
    print(f"smoothness                joint velocity rms {s['joint_velocity_rms']:.3g}, max {s['joint_velocity_max']:.3g} [rad/s or m/s]; "
          f"acceleration rms {s['joint_acceleration_rms']:.3g}")
    print(f"joint-limit violation     max {s['limit_violation_max']:.3g} [rad or m]")
    for line in trajectories.objective_lines(s):
        print(line)
    print(f"cost                      mean {s['cost_mean']:.4g} per trajectory")
    if "compare" in s:
        print(f"success (1 mm, 0.01 rad)  {s['success_rate']:.1%} of frames; native {s['native_success']:.1%}")
    print(f"time per solve            {s['time_per_solve_s'] * 1e3:.4g} ms ({s['timing']})")
    if "compare" in s:
        print("\n".join(compare.describe(s)))
    print(f"first solve               {s['first_call_seconds']:.1f} s; solver built in {s['construct_seconds']:.1f} s; "
          f"{_modules(s, s['warp_modules_compiled'])}")


def _run(args) -> int:
    _warp(args)
    from . import scenes

    _check_positive(args.batch, "--batch")
    _check_positive(args.repeats, "--repeats")
    log = Progress()
    scene = scenes.load_scene(args.scene)
    if args.batch is not None:
        scene = scene.replace(batch=args.batch)
    args.device = _device(args)
    log(f"starting ({COLD_NOTE})")
    if scene.kind == "contact":
        return _run_contact_scene(scene, args, log)
    if scene.frames is not None:
        return _run_trajectory_scene(scene, args, log)
    _, result, s = _solve_scene(scene, args.device, args.repeats, log)
    npz, js = scenes.write(result, os.path.join(args.out, f"{scene.name}.npz"))
    _write_summary(s, js)
    log(f"wrote {npz} and {js}")
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        _print_summary(s)
    return 0


def _run_contact_scene(scene, args, log) -> int:
    from . import contact

    result = contact.run(scene, args.device, log=log)
    npz, js = contact.write(result, args.out)
    log(f"wrote {npz} and {js}")
    s = {k: v for k, v in result.items() if k != "trajectory"}
    if args.json:
        print(json.dumps(s, indent=2, default=str))
    else:
        replaced = s.get("branch", {}).get("replaced")
        print(f"scene                     {s['scene']} ({s['worlds']} worlds, solver {s['solver']}, {s['device']})")
        if replaced is not None:
            groups = ", ".join(f"{g['size']} dofs x {g['instances']} ({g['configuration']})" for g in replaced)
            print(f"branch groups             {groups or 'none'}")
        print(f"time per substep          {s['seconds_per_substep'] * 1e3:.2f} ms (first {s['first_substep_seconds']:.2f} s, construction {s['construct_seconds']:.2f} s)")
        print(f"impulse max per substep   {', '.join(f'{v:.3g}' for v in s['impulse_max'])}")
    return 0


def _run_trajectory_scene(scene, args, log) -> int:
    from . import trajectories

    _, result, s = _solve_trajectory(trajectories.from_scene(scene), args.device, log)
    npz, js = trajectories.write(result, os.path.join(args.out, f"{scene.name}.npz"))
    _write_summary(s, js)
    log(f"wrote {npz} and {js}")
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        _print_traj_summary(s)
    return 0


def _regress_trajectory_scene(scene, device, log):
    from . import scenes, trajectories

    task = trajectories.from_scene(scene)
    prep = trajectories.prepare(task, device)
    runs = {}
    for name in ("branch", "native"):
        log(f"{scene.name}: {name}, {plural(task.problems, 'trajectory', 'trajectories')} x {task.frames} frames on {prep.loaded.model.device}")
        runs[name] = trajectories.solve(prep.with_solver(name, task.options if name == scene.solver else {}), log=log)
    passed, reason = trajectories.gate(runs["branch"], runs["native"])
    return scenes.GateRow(scene.name, passed, reason, trajectories.regress_row(runs["branch"]), trajectories.regress_row(runs["native"]),
                          kind="trajectory")


def _regress(args) -> int:
    _warp(args)
    from . import scenes

    _check_positive(args.batch, "--batch")
    log = Progress()
    paths = scenes.scene_paths(args.scenes or [scenes.shipped_scenes_dir()])
    loaded = [scenes.load_scene(p) for p in paths]  # every file parses before anything runs
    if args.batch is not None:
        loaded = [s.replace(batch=args.batch) for s in loaded]
    args.device = _device(args)  # an input error (exit 2), not a failed scene
    log(f"starting ({COLD_NOTE})")
    rows = []
    for scene in loaded:
        try:
            if scene.kind == "contact":
                from . import contact

                rows.append(contact.regress(scene, args.device, log))
                log(f"{scene.name}: {'pass' if rows[-1].passed else 'FAIL'} ({rows[-1].reason})")
                continue
            if scene.frames is not None:
                rows.append(_regress_trajectory_scene(scene, args.device, log))
                log(f"{scene.name}: {'pass' if rows[-1].passed else 'FAIL'} ({rows[-1].reason})")
                continue
            prep = scenes.prepare(scene, args.device)
            runs = {}
            for name in ("branch", "native"):
                log(f"{scene.name}: {name}, {plural(prep.n, 'problem')} x {scene.starts} starts on {prep.loaded.model.device}")
                runs[name] = scenes.solve(prep, name, repeats=1, log=log)
            passed, reason = scenes.gate(runs["branch"], runs["native"])
            rows.append(scenes.GateRow(scene.name, passed, reason, runs["branch"].summary(), runs["native"].summary()))
        except (ValueError, TypeError, NotImplementedError) as exc:
            rows.append(scenes.GateRow(scene.name, False, str(exc), kind=scene.kind))
        log(f"{scene.name}: {'pass' if rows[-1].passed else 'FAIL'} ({rows[-1].reason})")
    failed = [r.scene for r in rows if not r.passed]
    if args.json:
        print(json.dumps([{"scene": r.scene, "kind": r.kind, "passed": r.passed, "reason": r.reason, "branch": r.branch, "native": r.native}
                          for r in rows], indent=2))
    else:
        print(scenes.format_table(rows))
        print(f"\n{len(rows) - len(failed)}/{len(rows)} scenes pass the matched-accuracy gate" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


def _tune(args) -> int:
    _warp(args)
    from newton_branch.tuning import cache as tuning

    from .tune import format_record, tune

    log = Progress()
    if args.batch is None and not (args.import_file or args.export):
        raise ValueError("tune: give --batch B [B ...] (or --import FILE / --export FILE alone)")
    if args.batch is not None:
        _robot(args)
    args.device = _device(args)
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
        from .scenes import default_device, resolve_robot

        robot = resolve_robot(args.robot).name
        name = tuning.device_identity(args.device or default_device())["device_name"]
        n = cache.export(args.export, robot=robot, device_name=name)
        log(f"exported {n} entr{'y' if n == 1 else 'ies'} of {robot} on {name} to {args.export}")
    if record is not None:
        print(json.dumps(record, indent=2) if args.json else format_record(record))
    return 0


COMMANDS = {"plan": _plan, "ik": _ik, "traj": _traj, "tune": _tune, "run": _run, "regress": _regress}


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
