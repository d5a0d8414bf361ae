"""Configuration map of single-frame IK solves (paper Fig. 3, T=1 row): which (plan, schedule) wins.

For every robot x batch size B x configuration (``tuning.configs`` names; by default the paper's 16
candidates, ``--schedules`` chooses the schedule halves), times one linearize + factor + solve of the
paper's single-frame IK problem on random states under the protocol of docs/design.md (an eager call, then
a CUDA graph: 3 warm + 20 timed replays, median). Every row first passes an accuracy gate: the step of a few
instances matches the float64 oracle (``oracle.of_solver``) to a relative error below 1e-4. Writes
``solve_map.json`` and ``solve_map.png`` (winner per cell) under ``--out``; earlier runs' JSON is read too.

Usage::

    python bench/solve_map.py --out bench/results/<gpu>
    python bench/solve_map.py --device cpu --robots ur10 --batches 1 4 --out /tmp/map   # smoke run
"""

from __future__ import annotations

import argparse
import functools
import gc
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import ROOT, machine_info, pyplot, read_parts, save_figure, write_json
from newton_branch.schedule import TILE_KINDS
from newton_branch.tuning import configs
from newton_branch.tuning.ik import candidates

ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")  # shipped robots (newton_branch.assets), with the robot table's free root
BATCHES = (1, 4, 16, 64, 256, 1024, 4096, 16384)
PLANS = configs.ORDERS
# the schedule half of a configuration name (newton_branch.tuning.configs: ORDER/SCHEDULE[+specialize]), crossed with
# PLANS: every one of the IK candidates' (tuning.ik), in their order
SCHEDULES = tuple(dict.fromkeys(c.name.split("/", 1)[1] for c in candidates(cuda=False)))
# x PLANS: the paper's 16 single-frame candidates, the default (plan-specialised only the tile schedules)
CANDIDATES = tuple(s for s in SCHEDULES if not s.endswith("+specialize") or s.split("+")[0] in TILE_KINDS)
LETTER = {s: s[0].upper() + ("*" if s.endswith("+specialize") else "") for s in SCHEDULES}  # the map's cell labels
LEGACY = {s.replace("+specialize", "_specialized"): s for s in SCHEDULES if s.endswith("+specialize")}  # the JSON of earlier runs


def schedule_name(name: str) -> str:
    """A schedule in the one spelling (``"fused+specialize"``), also from the earlier ``"fused_specialized"``."""
    return LEGACY.get(name, name)


def configuration(plan: str, schedule: str) -> configs.Configuration:
    """The ``tuning.configs`` configuration of ``plan`` under ``schedule`` (either spelling)."""
    return configs.parse(f"{plan}/{schedule_name(schedule)}")


def configurations(result: dict) -> list[str]:
    """The configuration names a run timed: ``PLANS`` x its ``schedules`` (earlier runs without the key:
    those of its rows)."""
    schedules = result.get("schedules") or list(dict.fromkeys(r["schedule"] for r in result["rows"]))
    return [f"{p}/{schedule_name(s)}" for p in PLANS for s in schedules]


def configuration_of(row: dict) -> str:
    """The configuration name of a row or winner, of this run's JSON or an earlier one (``plan`` + ``schedule``)."""
    return row.get("configuration") or configuration(row["plan"], row["schedule"]).name


def make_problem(robot, B: int, device, seed: int = 0, frames: int | None = None):
    """The single-frame IK problem on random states (per frame, with ``frames``: every state array
    gets a frame axis after the instance axis): returns (problem, u, out array)."""
    import warp as wp

    import newton_branch as br
    from newton_branch.apps.problems import LIMITED_JOINTS, default_end_effectors, limit, orient, reach

    rng = np.random.default_rng(seed)
    n = robot.n_bodies
    lead = (B,) + ((frames,) if frames else ())
    pose = np.zeros(lead + (n, 7), np.float32)
    pose[..., :3] = rng.standard_normal(lead + (n, 3))
    quat = rng.standard_normal(lead + (n, 4))
    pose[..., 3:] = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    S = rng.standard_normal(lead + (robot.n_dofs, 6)).astype(np.float32) * 0.5
    q = rng.uniform(-1.5, 1.5, lead + (robot.n_dofs,)).astype(np.float32)
    u = br.tangents(robot, instances=B, frames=frames, q=wp.array(q, dtype=wp.float32, device=device))
    x = br.twists(u, pose=wp.array(pose, dtype=wp.transform, device=device), S=wp.array(S, dtype=wp.spatial_vector, device=device))
    ees = list(default_end_effectors(robot))
    E = len(ees)
    targets = wp.array(rng.standard_normal(lead + (E, 3)).astype(np.float32), dtype=wp.vec3, device=device)
    rot = rng.standard_normal(lead + (E, 4)).astype(np.float32)
    rot /= np.linalg.norm(rot, axis=-1, keepdims=True)
    prob = br.Problem()
    prob.add(reach, b=x[ees], target=targets, offset=(0.0, 0.0, 0.0))
    prob.add(orient, b=x[ees], target=wp.array(rot, dtype=wp.quat, device=device), offset=(0.0, 0.0, 0.0, 1.0))
    limited = [s + j for b, (s, d) in enumerate(zip(robot.dof_start, robot.dof_width)) if robot.joint_types[b] in LIMITED_JOINTS for j in range(d)]
    if limited:
        prob.add(limit, d=u.dofs[limited], lo=-1.0, hi=1.0, weight=10.0)
    lam = wp.array(np.full(B, 0.5, np.float32), dtype=wp.float32, device=device)
    prob.add(br.damping(u, weight=br.per_instance(lam)))
    out = wp.zeros(lead + (robot.n_dofs,), dtype=wp.float32, device=device)
    return prob, u, out


def oracle_error(solver, u, got: np.ndarray, instances) -> float:
    """The largest relative error (max-norm) of the step ``got[i]`` (``(n_dofs,)``, or ``(T, n_dofs)``
    with frames) against the float64 oracle's, over ``instances``."""
    from newton_branch import oracle

    sym = solver.plan.symbolic
    robot = u.robot
    worst = 0.0
    for i in instances:
        d = oracle.of_solver(solver, i)
        z = d.step()
        want = np.zeros((u.n_frames, robot.n_dofs))  # frame-major, as Step.dofs
        for t in range(u.n_frames):
            for b in range(robot.n_bodies):
                if robot.dof_width[b]:
                    s0 = robot.dof_start[b]
                    want[t, s0 : s0 + robot.dof_width[b]] = d.block(z, sym.block_id(u, b, t))
        want = want.reshape(np.shape(got[i]))
        worst = max(worst, float(np.abs(got[i] - want).max() / max(np.abs(want).max(), 1e-12)))
    return worst


def solve_once(solver, u, out) -> None:
    """One linear solve as timed: linearize, factor and solve, the step read into ``out``."""
    solver.linearize()
    solver.step().dofs(u, out=out)


def time_cell(robot, B: int, plan_name: str, schedule: str, device, warm: int, timed: int, check: int) -> dict:
    import warp as wp

    import newton_branch as br
    from newton_branch.apps import timing

    config = configuration(plan_name, schedule)
    prob, u, out = make_problem(robot, B, device)
    plan = br.plan(prob, getattr(br.order, plan_name)(u))
    specialize = config.specialize
    t0 = time.perf_counter()
    solver = br.compile(plan, getattr(br.Schedule, config.schedule)(plan), device=device, specialize=specialize)
    compile_s = time.perf_counter() - t0
    solve = functools.partial(solve_once, solver, u, out)
    t0 = time.perf_counter()
    solve()
    wp.synchronize_device(device)
    first_call_s = time.perf_counter() - t0
    err = oracle_error(solver, u, out.numpy(), range(min(check, B)))
    flags = bool(solver.failed().any())
    times = list(timing.measure(solve, device, warm=warm, timed=timed).ms)
    rep = solver.report()
    row = {
        "plan": plan_name, "schedule": schedule_name(schedule), "configuration": config.name, "B": B,
        "ms": statistics.median(times), "ms_min": min(times), "replays": len(times),
        "compile_s": compile_s, "first_call_s": first_call_s, "specialize": specialize,
        "load_s": rep["load_seconds"], "modules_compiled": rep["modules_compiled"], "modules_cached": rep["modules_cached"],
        "oracle_rel_err": err, "pivot_failed": flags, "gate": bool(err < 1e-4 and not flags and np.isfinite(err)),
        "launches_per_solve": rep["launches_per_solve"] + rep["linearize_launches"],
        "workspace_bytes_per_instance": rep["workspace_bytes_per_instance"],
    }
    del solve, solver, plan, prob
    gc.collect()
    return row


def summarize(result: dict) -> dict:
    """Each fixed configuration's ratio to the per-cell winner (geometric mean and worst), and the
    best configuration per robot and batch size (configuration names; earlier runs' JSON read too)."""
    names = configurations(result)
    rows = {(r["robot"], r["B"], configuration_of(r)): r for r in result["rows"]}
    ratios = {}
    for name in names:
        rs = []
        for key, win in result["winners"].items():
            robot, B = key.split("/")
            row = rows[robot, int(B), name]
            rs.append(row["ms"] / win["ms"] if row["gate"] else float("inf"))
        finite = np.isfinite(rs).all() if rs else False
        ratios[name] = {"geomean": float(np.exp(np.mean(np.log(rs)))) if rs and finite else None,
                        "worst": float(max(rs)) if rs else None}
    result["fixed_configurations"] = ratios
    best = min((k for k, v in ratios.items() if v["geomean"] is not None), key=lambda k: ratios[k]["geomean"], default=None)
    result["best_fixed_configuration"] = best
    per_robot = {}
    for robot in result["robots"]:  # the best single configuration of each robot's row, and its worst cell
        cells = {k: w for k, w in result["winners"].items() if k.split("/")[0] == robot}
        fixed = {}
        for name in names:
            found = [rows.get((robot, int(k.split("/")[1]), name)) for k in cells]
            if cells and all(r is not None and r["gate"] for r in found):
                rs = [r["ms"] / cells[f"{robot}/{r['B']}"]["ms"] for r in found]
                fixed[name] = (float(np.exp(np.mean(np.log(rs)))), float(max(rs)))
        if fixed:
            k = min(fixed, key=lambda c: fixed[c][0])
            per_robot[robot] = {"best_fixed_configuration": k, "geomean": fixed[k][0], "worst": fixed[k][1],
                                "winners": {key.split("/")[1]: configuration_of(w) for key, w in cells.items()}}
    result["per_robot"] = per_robot
    return result


def write(result: dict, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    summarize(result)
    write_json(out / "solve_map.json", result, indent=2)
    plot(result, out / "solve_map.png")
    print(json.dumps(result["fixed_configurations"], indent=1))
    print(f"best fixed configuration: {result['best_fixed_configuration']}")
    for name, r in result["per_robot"].items():
        print(f"{name:9s} best fixed {r['best_fixed_configuration']:30s} geomean {r['geomean']:.3f}x worst {r['worst']:.3f}x "
              f"of the per-cell winner; winners: {r['winners']}")
    print(f"wrote {out / 'solve_map.json'} and {out / 'solve_map.png'}")


def merge(paths, out: Path):
    """Join the JSON of several runs on one machine (e.g. robots split over two calls)."""
    parts = read_parts(paths)
    result = dict(parts[0])
    result["robots"] = [r for part in parts for r in part["robots"]]
    result["rows"] = [row for part in parts for row in part["rows"]]
    result["winners"] = {k: v for part in parts for k, v in part["winners"].items()}
    result["runs"] = [part["machine"] for part in parts]
    write(result, out)


def plot(result: dict, path: Path):
    plt = pyplot()
    import matplotlib

    robots = result["robots"]
    batches = result["batches"]
    names = configurations(result)
    cmap = plt.get_cmap("tab20")
    fig, ax = plt.subplots(figsize=(1.2 * len(batches) + 3, 0.7 * len(robots) + 2))
    grid = np.full((len(robots), len(batches)), np.nan)
    for r, robot in enumerate(robots):
        for c, B in enumerate(batches):
            win = result["winners"].get(f"{robot}/{B}")
            if win is None:
                continue
            name = configuration_of(win)
            grid[r, c] = names.index(name)
            ax.text(c, r, f"{LETTER[name.split('/', 1)[1]]}\n{win['ms']:.3g} ms", ha="center", va="center", fontsize=7)
    ax.imshow(grid, cmap=matplotlib.colors.ListedColormap([cmap(i) for i in range(len(names))]), vmin=-0.5,
              vmax=len(names) - 0.5, aspect="auto")
    ax.set_xticks(range(len(batches)), [str(b) for b in batches])
    ax.set_yticks(range(len(robots)), robots)
    ax.set_xlabel("batch size B")
    handles = [matplotlib.patches.Patch(color=cmap(i), label=c) for i, c in enumerate(names)]
    ax.legend(handles=handles, bbox_to_anchor=(1.01, 1), loc="upper left", fontsize=7, title="plan/schedule")
    m = result["machine"]
    ax.set_title(f"fastest gate-passing configuration per cell (single-frame IK, linearize+factor+solve)\n"
                 f"{m.get('gpu') or m['device']}, {m['date'][:10]}", fontsize=8)
    save_figure(fig, path, dpi=130)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--batches", nargs="+", type=int, default=list(BATCHES))
    parser.add_argument("--device", default=None)
    parser.add_argument("--warm", type=int, default=3)
    parser.add_argument("--timed", type=int, default=20)
    parser.add_argument("--check", type=int, default=4, help="instances compared with the float64 oracle per cell")
    parser.add_argument("--schedules", nargs="+", default=list(CANDIDATES), choices=list(SCHEDULES), type=schedule_name,
                        help="schedule halves of configuration names, crossed with the plans (e.g. fused+specialize)")
    parser.add_argument("--time-limit", type=float, default=None, help="seconds: stop starting new cells after this, write what exists")
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" / "solve_map"))
    parser.add_argument("--merge", nargs="+", default=None, metavar="JSON", help="join earlier runs' JSON into --out and plot")
    args = parser.parse_args(argv)
    if args.merge:
        merge(args.merge, Path(args.out))
        return 0

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from newton_branch.apps.robots import load_robot

    device = args.device or ("cuda:0" if wp.is_cuda_available() else "cpu")
    result = {"benchmark": "solve_map", "machine": machine_info(device), "robots": args.robots, "batches": args.batches,
              "schedules": args.schedules,
              "protocol": "eager call, then CUDA graph: 3 warm + 20 timed replays with sync, median; gate: oracle rel. err < 1e-4",
              "rows": [], "winners": {}}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    for name in args.robots:
        robot = load_robot(name, device=device).articulation  # the robot table's free root
        for B in args.batches:
            if args.time_limit is not None and time.perf_counter() - started > args.time_limit:
                print(f"time limit reached: skipping {name} B={B} and later cells", flush=True)
                result.setdefault("skipped", []).append(f"{name}/{B}")
                continue
            cell = []
            for plan_name in PLANS:
                for schedule in args.schedules:
                    row = time_cell(robot, B, plan_name, schedule, device, args.warm, args.timed, args.check)
                    row["robot"] = name
                    result["rows"].append(row)
                    cell.append(row)
                    print(f"{name:9s} B={B:6d} {row['configuration']:30s} {row['ms']:10.4f} ms  compile {row['compile_s']:6.2f} s"
                          f"  first call {row['first_call_s']:7.3f} s  oracle err {row['oracle_rel_err']:.2e}"
                          f"  {'ok' if row['gate'] else 'GATE FAILED'}", flush=True)
            passing = [r for r in cell if r["gate"]]
            if passing:
                best = min(passing, key=lambda r: r["ms"])
                result["winners"][f"{name}/{B}"] = {k: best[k] for k in ("configuration", "plan", "schedule", "ms")}
            write_json(out / "solve_map.json", result, indent=2)
    write(result, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
