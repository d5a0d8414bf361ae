"""``newton-branch ik``: batched multi-start IK under the paper's protocol, its parser, its run and its summary (docs/cli.md)."""

from __future__ import annotations

import argparse
import os
import time

from newton_branch import (
    schedule as schedule_kinds,  # pure Python: no Warp import before the help text
)
from newton_branch.tuning.configs import AUTO, ORDERS  # pure Python too

from . import compare  # pure Python too
from .cli_common import (
    COLD_NOTE,
    COMPARE_HELP,
    COMPILE_HELP,
    EE_HELP,
    FLOATING_HELP,
    ROBOT_HELP,
    TUNING_CACHE_HELP,
    check_positive,
    check_solver,
    device_of,
    fmt,
    modules_line,
    print_result,
    robot_of,
    warp_setup,
    write_summary,
)
from .compare import CHOICES as COMPARE_CHOICES
from .progress import Progress, count_modules, plural  # pure Python too

IK_DEFAULT_BATCH = 64


JSON_KEYS_HELP = (
    "JSON keys: scene, scene_file, robot, robot_name, floating, dofs, end_effectors, locked_joints, targets, seed, scale, batch, starts, iterations, solver, plan, schedule, device, device_name, "
    "position_error_{median,p95,max} [m], rotation_error_{median,p95,max} [rad], position_rms, rotation_rms, "
    "limit_violation_max, success_rate (1 mm and 0.01 rad), cost_total, time_per_solve_s, solve_times_s, timing, "
    "compile_seconds, first_solve_seconds, modules_compiled, kernel_cache, warp_modules (compiled, loaded), branch_compile, plan_report, "
    "versions, date; first_solve_s (from the command's start), configurations {first, final}, background_compile_s; with --compare "
    "native: native_ms, ratio_to_native (ours / native), native_success, compare."
)


def add_parser(sub) -> None:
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


def _ik_scene(args, robot):
    check_positive(args.batch, "--batch")
    check_positive(args.starts, "--starts")
    check_positive(args.iterations, "--iterations")
    check_positive(args.repeats, "--repeats")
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
    warp_setup(args)
    from .scene_files import Scene  # Newton and the adapters: after every check above
    from .scenes import read_targets

    batch = args.batch if args.batch is not None else (None if targets != "perturbed" else IK_DEFAULT_BATCH)
    scene = Scene(name=robot.name, robot=robot.path, floating=robot.floating if args.floating is None else args.floating,
                  end_effectors=tuple(args.ee) if args.ee else robot.end_effectors, batch=batch, starts=args.starts, iterations=args.iterations,
                  solver=args.solver, solver_options=options, locked_joints=tuple(args.lock or ()), targets=targets, seed=args.seed,
                  scale=args.scale, rotations=not args.position_only, posture_weight=args.posture_weight)
    if targets != "perturbed":
        read_targets(scene)  # the file's own errors (shapes, NaN) before the command starts any work
    return scene


def solve_scene(scene, device, repeats, log):
    """``(prepared, result, summary)`` of a single-frame IK scene; the summary's ``warp_modules`` counts the
    Warp modules loaded and compiled from loading the robot to the end of the timed solves."""
    from . import scenes
    from .scene_common import robot_name

    t0 = time.perf_counter()
    with count_modules() as counted:
        log(f"loading {robot_name(scene.robot)} ({scene.robot}) on {device or scenes.default_device()}")
        prep = scenes.prepare(scene, device, log=log)
        log(f"targets ready in {time.perf_counter() - t0:.1f} s: {plural(prep.n, 'problem')}, end-effectors {', '.join(prep.links)}")
        result = scenes.solve(prep, repeats=repeats, log=log)
    s = result.summary()
    s["warp_modules"] = {"compiled": counted.compiled, "loaded": counted.loaded}
    return prep, result, s


def print_summary(s: dict) -> None:
    plan = f" ({s['plan']} plan, {'plan-specialised ' if s.get('specialize') else ''}{s['schedule']} schedule)" if s["plan"] else ""
    print(f"robot       {s['robot_name']} ({s['dofs']} dofs{', floating' if s['floating'] else ''})")
    print(f"solver      {s['solver']}{plan} on {s['device']} ({s['device_name']})")
    conf = s.get("configuration")
    if conf:
        print(f"chosen by   {conf['source']}: {conf['why']}")
    print(f"problems    {s['batch']} x {s['starts']} starts, {s['iterations']} LM iterations; end-effectors {', '.join(s['end_effectors'])}")
    print(f"targets     {s['targets']}" + (f" nominal pose (seed {s['seed']}, scale {s['scale']:g})" if s["targets"] == "perturbed" else ""))
    print(f"{'':26}{'median':>10}{'p95':>10}{'max':>10}")
    print(f"{'position error [mm]':26}" + "".join(f"{fmt(s['position_error_' + k], 1e3):>10}" for k in ("median", "p95", "max")))
    print(f"{'rotation error [mrad]':26}" + "".join(f"{fmt(s['rotation_error_' + k], 1e3):>10}" for k in ("median", "p95", "max")))
    print(f"joint-limit violation     max {s['limit_violation_max']:.3g} [rad or m]")
    def solved(rate: float) -> str:
        return f"{rate:.1%} ({round(rate * s['batch'])}/{s['batch']})"

    native = f"; native {solved(s['native_success'])}" if "native_success" in s else ""
    print(f"success (1 mm, 0.01 rad)  {solved(s['success_rate'])}{native}")
    print(f"time per solve            {s['time_per_solve_s'] * 1e3:.4g} ms ({s['timing']})")
    if "compare" in s:
        print("\n".join(compare.describe(s)))
    print(f"compile                   {s['compile_seconds']:.1f} s, {modules_line(s, s['modules_compiled'])}")
    first, final = (s.get("configurations") or {}).get("first"), (s.get("configurations") or {}).get("final")
    if first != final:
        print(f"first solve               {s['first_solve_s']:.1f} s after the start, on {first}; {final} compiled in the background "
              f"({s['background_compile_s'] or float('nan'):.1f} s) and was timed")


def run(args) -> int:
    log, started = Progress(), time.time()  # first_solve_s counts from here, as the progress lines do
    robot = robot_of(args)
    check_solver(args, "ik")
    scene = _ik_scene(args, robot)
    from . import compiling, scenes

    device = device_of(args)
    log(f"starting ({COLD_NOTE})")
    prep, result, s = solve_scene(scene, device, args.repeats, log)
    s.update(compiling.record(result.solver_obj, result.first_solution_time - started))
    log(f"solved: {s['time_per_solve_s'] * 1e3:.4g} ms per solve")
    if args.compare:
        s.update(compare.ik(prep, result, args.repeats, log))
        log(f"compared: ours {s['time_per_solve_s'] * 1e3:.4g} ms, native {s['native_ms']:.4g} ms per solve")
    if args.out:
        write_summary(s, scenes.write(result, args.out), log)
    return print_result(s, args, print_summary)
