"""Planning-time benchmark (paper Table III, "planning"): symbolic view + plan + report, on the CPU.

Times ``br.plan`` on a freshly built problem (the symbolic view is built inside it) and then
``plan.report()``, for the paper's IK problems: single-frame tree and dense plans, and trajectory
frame plans (chronological and cyclic) over horizons T. Medians over repeated runs. Writes
``plan_time.json`` and ``plan_time.png`` under ``bench/results/<machine>/``.

Targets (issue 2): single-frame G1 plans under 5 ms; G1 and H1 trajectory plans at T=2048 under 1.5 s.

Usage::

    python bench/plan_time.py                      # G1 and H1, T in 128 512 2048
    python bench/plan_time.py --frames 128 2048 --repeat 5 --out bench/results/my-machine
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import ROOT, machine_info, pyplot, save_figure, write_json

# shipped robots (newton_branch.assets) and their end-effector sets: name -> links, or None for every leaf
ROBOTS = {
    "g1": {"hands+feet": None},
    "h1": {
        "hands+feet": ["left_hand_link", "right_hand_link", "left_ankle_link", "right_ankle_link"],
        "all leaves (fingertips+feet)": None,
    },
}
SINGLE_FRAME_TARGET_MS = 5.0
TRAJECTORY_TARGET_MS = 1500.0


def time_plan(build, make_order, repeat: int) -> dict:
    """Median plan and report times over ``repeat`` runs, each on a freshly built problem."""
    import newton_branch as br

    plan_ms, report_ms, plan = [], [], None
    for _ in range(repeat):
        ik = build()
        order = make_order(ik.u)
        plan = None
        gc.collect()
        t0 = time.perf_counter()
        plan = br.plan(ik.problem, order)
        t1 = time.perf_counter()
        report = plan.report()
        t2 = time.perf_counter()
        plan_ms.append((t1 - t0) * 1e3)
        report_ms.append((t2 - t1) * 1e3)
    total = [a + b for a, b in zip(plan_ms, report_ms)]
    return {
        "fronts": report.fronts,
        "classes": len(report.classes),
        "depth": report.depth,
        "max_separator": report.max_separator,
        "nnz_L": report.nnz_L,
        "storage_bytes": report.storage_bytes,
        "plan_ms": statistics.median(plan_ms),
        "report_ms": statistics.median(report_ms),
        "total_ms": statistics.median(total),
        "runs": repeat,
    }


def run(args) -> dict:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    import newton_branch as br
    from newton_branch.apps.problems import ik_problem
    from newton_branch.apps.robots import load_robot

    orders = {
        "tree": br.order.tree,
        "dense": br.order.dense,
        "frames chrono": lambda u: br.order.frames(u, time="chrono"),
        "frames cyclic": lambda u: br.order.frames(u, time="cyclic"),
    }
    rows = []
    for name in args.robots:
        ee_sets = ROBOTS[name]
        robot = load_robot(name).articulation  # the robot table's free root
        for ee_name, ees in ee_sets.items():
            cases = [("tree", None, args.repeat_single), ("dense", None, args.repeat_single)]
            cases += [(o, T, args.repeat) for T in args.frames for o in ("frames chrono", "frames cyclic")]
            for order_name, T, repeat in cases:
                row = time_plan(lambda r=robot, T=T, e=ees: ik_problem(r, frames=T, end_effectors=e), orders[order_name], repeat)
                target = SINGLE_FRAME_TARGET_MS if T is None else TRAJECTORY_TARGET_MS
                row.update(robot=name, end_effectors=ee_name, order=order_name, frames=T or 1, target_ms=target,
                           meets_target=row["total_ms"] < target)
                rows.append(row)
                print(f"{name:3s} {ee_name:28s} {order_name:14s} T={T or 1:5d}  plan {row['plan_ms']:9.2f} ms"
                      f"  report {row['report_ms']:8.2f} ms  total {row['total_ms']:9.2f} ms"
                      f"  (target {target:.0f} ms: {'ok' if row['meets_target'] else 'MISSED'})", flush=True)
    return {"benchmark": "plan_time", "machine": machine_info("cpu"), "rows": rows,
            "protocol": "median over runs of br.plan (incl. the symbolic view) + plan.report() on a freshly built problem"}


def plot(result: dict, path: Path):
    plt = pyplot()
    rows = result["rows"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [2, 1]})
    series = {}
    for r in rows:
        if r["frames"] > 1:
            series.setdefault((r["robot"], r["end_effectors"], r["order"]), []).append((r["frames"], r["total_ms"]))
    for (robot, ee, order), pts in sorted(series.items()):
        pts.sort()
        ax1.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", linestyle="-" if "cyclic" in order else "--",
                 label=f"{robot.upper()} ({ee}), {order}")
    ax1.axhline(TRAJECTORY_TARGET_MS, color="k", linewidth=0.8, linestyle=":", label="target 1.5 s at T=2048")
    ax1.set_xscale("log", base=2)
    ax1.set_yscale("log")
    ax1.set_xlabel("horizon T (frames)")
    ax1.set_ylabel("planning time (ms): plan + report")
    ax1.set_title("trajectory IK plans")
    ax1.legend(fontsize=7)
    single = [r for r in rows if r["frames"] == 1]
    labels = [f"{r['robot'].upper()} {r['order']}\n({r['end_effectors']})" for r in single]
    ax2.barh(range(len(single)), [r["total_ms"] for r in single], color="tab:blue")
    ax2.axvline(SINGLE_FRAME_TARGET_MS, color="k", linewidth=0.8, linestyle=":")
    ax2.set_yticks(range(len(single)), labels, fontsize=7)
    ax2.set_xlabel("planning time (ms)")
    ax2.set_title("single-frame IK plans (target 5 ms)")
    m = result["machine"]
    fig.suptitle(f"newton-branch planning time on {m['cpu']} ({m['cores']} cores), {m['date'][:10]}", fontsize=9)
    save_figure(fig, path, dpi=120)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--frames", nargs="+", type=int, default=[128, 512, 2048])
    parser.add_argument("--repeat", type=int, default=3, help="runs per trajectory case")
    parser.add_argument("--repeat-single", type=int, default=50, help="runs per single-frame case")
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" / "cpu-2core"))
    args = parser.parse_args(argv)
    result = run(args)
    out = Path(args.out)
    write_json(out / "plan_time.json", result, indent=2)
    plot(result, out / "plan_time.png")
    print(f"wrote {out / 'plan_time.json'} and {out / 'plan_time.png'}")
    missed = [r for r in result["rows"] if not r["meets_target"]]
    return 1 if missed else 0


if __name__ == "__main__":
    sys.exit(main())
