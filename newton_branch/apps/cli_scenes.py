"""``newton-branch run`` and ``regress``: one scene file, or every scene with branch and native under the gate (docs/scenes.md)."""

from __future__ import annotations

import json
import os

from . import cli_ik, cli_traj
from .cli_common import (
    COLD_NOTE,
    check_positive,
    device_of,
    print_result,
    warp_setup,
    write_summary,
)
from .progress import Progress, plural  # pure Python too


def add_parsers(sub) -> None:
    p = sub.add_parser("run", help="solve one scene file and write its configurations (.npz) and metrics (.json)",
                       description="Solve a scene (TOML; see scenes/ and docs/scenes.md) and write DIR/<name>.npz and "
                                   "DIR/<name>.json.", epilog=cli_ik.JSON_KEYS_HELP)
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


def run(args) -> int:
    warp_setup(args)
    from . import scenes
    from .scene_files import load_scene

    check_positive(args.batch, "--batch")
    check_positive(args.repeats, "--repeats")
    log = Progress()
    scene = load_scene(args.scene)
    if args.batch is not None:
        scene = scene.replace(batch=args.batch)
    args.device = device_of(args)
    log(f"starting ({COLD_NOTE})")
    if scene.kind == "contact":
        return _run_contact_scene(scene, args, log)
    if scene.frames is not None:
        return _run_trajectory_scene(scene, args, log)
    _, result, s = cli_ik.solve_scene(scene, args.device, args.repeats, log)
    write_summary(s, scenes.write(result, os.path.join(args.out, f"{scene.name}.npz")), log)
    return print_result(s, args, cli_ik.print_summary)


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

    _, result, s = cli_traj.solve_trajectory(trajectories.from_scene(scene), args.device, log)
    write_summary(s, trajectories.write(result, os.path.join(args.out, f"{scene.name}.npz")), log)
    return print_result(s, args, cli_traj.print_summary)


def _regress_trajectory_scene(scene, device, log):
    from . import trajectories
    from .scene_common import GateRow

    task = trajectories.from_scene(scene)
    prep = trajectories.prepare(task, device)
    runs = {}
    for name in ("branch", "native"):
        log(f"{scene.name}: {name}, {plural(task.problems, 'trajectory', 'trajectories')} x {task.frames} frames on {prep.loaded.model.device}")
        runs[name] = trajectories.solve(prep.with_solver(name, task.options if name == scene.solver else {}), log=log)
    passed, reason = trajectories.gate(runs["branch"], runs["native"])
    return GateRow(scene.name, passed, reason, trajectories.regress_row(runs["branch"]), trajectories.regress_row(runs["native"]),
                   kind="trajectory")


def regress(args) -> int:
    warp_setup(args)
    from . import scenes
    from .scene_common import GateRow
    from .scene_files import load_scene, scene_paths, shipped_scenes_dir
    from .scene_gate import format_table, gate

    check_positive(args.batch, "--batch")
    log = Progress()
    paths = scene_paths(args.scenes or [shipped_scenes_dir()])
    loaded = [load_scene(p) for p in paths]  # every file parses before anything runs
    if args.batch is not None:
        loaded = [s.replace(batch=args.batch) for s in loaded]
    args.device = device_of(args)  # an input error (exit 2), not a failed scene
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
            passed, reason = gate(runs["branch"], runs["native"])
            rows.append(GateRow(scene.name, passed, reason, runs["branch"].summary(), runs["native"].summary()))
        except (ValueError, TypeError, NotImplementedError) as exc:
            rows.append(GateRow(scene.name, False, str(exc), kind=scene.kind))
        log(f"{scene.name}: {'pass' if rows[-1].passed else 'FAIL'} ({rows[-1].reason})")
    failed = [r.scene for r in rows if not r.passed]
    if args.json:
        print(json.dumps([{"scene": r.scene, "kind": r.kind, "passed": r.passed, "reason": r.reason, "branch": r.branch, "native": r.native}
                          for r in rows], indent=2))
    else:
        print(format_table(rows))
        print(f"\n{len(rows) - len(failed)}/{len(rows)} scenes pass the matched-accuracy gate" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0
