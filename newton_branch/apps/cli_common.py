"""What every ``newton-branch`` command shares: the help texts, the early checks (robot, solver, positive
counts), Warp's set-up, the device, the summary file and the cold-compile note."""

from __future__ import annotations

import json

from .progress import describe_cache

COMPILE_HELP = ("branch: 'background' (default) solves at once on a configuration ready in seconds while the chosen one compiles "
                "in another process, then times the chosen one; 'wait' compiles the chosen one first")
ROBOT_HELP = ("a shipped robot (ur10, fr3, allegro, anymal, g1, g1_mjcf, g1_hands, g1_hands_mjcf, h1), a URDF or MJCF file, "
              "or a Newton bundled asset name (default: quadruped.urdf)")


FLOATING_HELP = "give the root a free joint where the file has none (default: a shipped robot's own, e.g. on for g1)"


EE_HELP = "end-effector link (repeatable; default: the leaf links; a wrong name is refused with the list of links)"


COMPARE_HELP = ("also solve with Newton's native solver, timed the same way in this process: the summary adds native's time, "
                "ours / native, both success rates and the matched-accuracy gate (JSON: native_ms, ratio_to_native, native_success)")


TUNING_CACHE_HELP = "default $NEWTON_BRANCH_TUNING or ~/.cache/newton_branch/tuning.json"


def warp_setup(args):
    """Warp, quiet (no per-module load lines, no init banner) unless ``--verbose``."""
    import warp as wp

    from newton_branch.runtime.warp_log import set_verbose

    set_verbose(getattr(args, "verbose", False))
    return wp


def device_of(args) -> str | None:
    """``--device`` checked against this machine's Warp devices (``None``: the command's default)."""
    if args.device is None:
        return None
    from newton_branch.runtime.devices import check_device

    return str(check_device(args.device, "--device"))


def check_positive(value, option: str) -> None:
    if value is not None and value < 1:
        raise ValueError(f"{option} must be at least 1, got {value}")


def robot_of(args):
    """The robot ``args.robot`` names (``robots.resolve``) with its ``--ee`` links checked against the file's
    text (``robots.check_links``): both before Newton is imported, so a wrong name is refused at once."""
    from .robots import check_links
    from .scene_common import resolve_robot

    source = resolve_robot(args.robot)
    check_links(source, getattr(args, "ee", None), getattr(args, "floating", None))
    return source


def check_solver(args, kind: str) -> None:
    """``--solver`` against the registry's solvers of ``kind``, and ``--compare native`` against it."""
    from newton_branch import registry

    names = registry.available(kind)
    if args.solver not in names:
        what = "trajectory solver" if kind == "trajectory" else "solver"
        raise ValueError(f"--solver: unknown {what} {args.solver!r}; available: {', '.join(names)}")
    if getattr(args, "compare", None) == args.solver:
        raise ValueError(f"--compare {args.compare} with --solver {args.solver}: the solver is the one compared with; "
                         f"drop one (e.g. --solver branch, the default)")


def write_summary(s: dict, written: tuple, log) -> None:
    """The command's summary ``s`` (with what the command added to the run's own) as the JSON beside the written
    ``(npz, json)`` of ``--out``, and the progress line naming both."""
    npz, js = written
    with open(js, "w") as f:
        f.write(json.dumps(s, indent=2) + "\n")
    log(f"wrote {npz} and {js}")


def print_result(s: dict, args, print_summary) -> int:
    """The summary ``s`` on stdout: as JSON with ``--json``, else ``print_summary``'s lines; the exit status (0)."""
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print_summary(s)
    return 0


def fmt(v, scale=1.0):
    return "-" if v is None else f"{v * scale:.3g}"


COLD_NOTE = ("a first run compiles Warp kernels: minutes on a CPU, and on CUDA up to about 5 minutes for a robot of 50 dofs "
             "(its plan-specialised kernel); Warp's kernel cache makes later runs fast")


def modules_line(s: dict, compiled: int) -> str:
    """What the summary ``s`` says about Warp's kernel cache: ``N of M Warp modules compiled`` where the
    command counted the modules (``warp_modules``), else the run's own count of compiled modules."""
    counted = s.get("warp_modules")
    return describe_cache(counted["compiled"], counted["loaded"]) if counted else describe_cache(compiled)
