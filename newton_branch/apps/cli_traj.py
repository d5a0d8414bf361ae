"""``newton-branch traj``: waypoint-tracking trajectories, their parser, run and summary (docs/cli.md)."""

from __future__ import annotations

import argparse

from newton_branch import (
    schedule as schedule_kinds,  # pure Python: no Warp import before the help text
)
from newton_branch.tuning.configs import AUTO, TIMES  # pure Python too

from . import compare  # pure Python too
from .cli_common import (
    COLD_NOTE,
    COMPARE_HELP,
    COMPILE_HELP,
    EE_HELP,
    FLOATING_HELP,
    ROBOT_HELP,
    TUNING_CACHE_HELP,
    check_solver,
    device_of,
    modules_line,
    print_result,
    robot_of,
    warp_setup,
    write_summary,
)
from .compare import CHOICES as COMPARE_CHOICES
from .progress import Progress, count_modules  # pure Python too


def add_parser(sub) -> None:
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


def run(args) -> int:
    log = Progress()
    robot = robot_of(args)
    check_solver(args, "trajectory")
    warp_setup(args)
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
    device = device_of(args)
    log(f"starting ({COLD_NOTE})")
    prep, result, s = solve_trajectory(task, device, log)
    log(f"solved: {s['time_per_solve_s'] * 1e3:.4g} ms per solve")
    if args.compare:
        s.update(compare.trajectory(prep, result, log))
        log(f"compared: ours {s['time_per_solve_s'] * 1e3:.4g} ms, native {s['native_ms']:.4g} ms per solve")
    if args.out:
        write_summary(s, trajectories.write(result, args.out), log)
    if args.plot:
        log(f"wrote {trajectories.plot(result, args.plot)}")
    return print_result(s, args, print_summary)


def solve_trajectory(task, device, log):
    """``(prepared, result, summary)`` of a trajectory task; ``warp_modules`` as ``_solve_scene``'s."""
    from . import trajectories

    with count_modules() as counted:
        prep = trajectories.prepare(task, device, log=log)
        result = trajectories.solve(prep, log=log)
    s = trajectories.summary(result)
    s["warp_modules"] = {"compiled": counted.compiled, "loaded": counted.loaded}
    return prep, result, s


def print_summary(s: dict) -> None:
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
          f"{modules_line(s, s['warp_modules_compiled'])}")
