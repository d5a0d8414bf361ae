"""Split tile factors on the G1 trajectory's cyclic-frames plan (issue "Kernel generator II").

The plan's widest front class (35; 70) compiled under the tile schedules (cooperative, fused, table-driven
and plan-specialised) at the device's shared-memory budget (the plain factor) and at smaller budgets that
force the split factor; per row the shared memory per block, the kernels compiled, the classes that run
split, the oracle error, whether a second run is bit-identical (a race moves it) and the median time of
linearize + factor + solve (CUDA graph, 3 warm + 20 timed). bench/README.md ("split_factor.py").

Usage::

    python bench/split_factor.py --out bench/results/<gpu>
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import ROOT, machine_info, write_json
from bench.solve_map import ROBOTS, make_problem, oracle_error, solve_once


def trajectory_problem(robot, B: int, T: int, device, seed: int = 0):
    """The single-frame IK problem of ``bench/solve_map.py`` per frame (states drawn per frame) plus a
    smoothness residual on adjacent frames: returns (problem, u, out array ``(B, T, n_dofs)``)."""
    from newton_branch.apps.problems import smooth

    prob, u, out = make_problem(robot, B, device, seed=seed, frames=T)
    prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=30.0, weight=0.05)
    return prob, u, out


def row(robot, B: int, T: int, kind: str, specialize: bool, budget, device, check: int) -> dict:
    import warp as wp

    import newton_branch as br
    from newton_branch.apps import timing

    prob, u, out = trajectory_problem(robot, B, T, device)
    plan = br.plan(prob, br.order.frames(u, time="cyclic"))
    t0 = time.perf_counter()
    solver = br.compile(plan, getattr(br.Schedule, kind)(plan), device=device, specialize=specialize, shared_memory_budget=budget)
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(2):  # the same inputs twice: a race moves the result
        solver.work.fill_(float("nan"))
        out.fill_(float("nan"))
        solve_once(solver, u, out)
        runs.append(out.numpy().copy())
    err = oracle_error(solver, u, runs[0], range(min(check, B)))
    times = []
    if wp.get_device(device).is_cuda:  # the CPU runs are smoke runs: not timed
        times = list(timing.measure(functools.partial(solve_once, solver, u, out), device).ms)
    r = solver.report()
    return {
        "schedule": kind, "specialize": specialize, "B": B, "T": T, "budget_requested": budget,
        "shared_memory_budget": r["shared_memory_budget"], "split_classes": r["split_classes"],
        "shared_memory_bytes_per_block": r["shared_memory_bytes_per_block"],
        "shared_memory_bytes_per_block_compiled": r["shared_memory_bytes_per_block_compiled"],
        "classes": r["plan"]["classes"], "launches_per_solve": r["launches_per_solve"],
        "oracle_rel_err": err, "bit_identical_rerun": bool(np.array_equal(runs[0], runs[1], equal_nan=True)),
        "finite": bool(np.isfinite(runs[0]).all()), "pivot_failed": bool(solver.failed().any()),
        "ms": statistics.median(times) if times else None, "compile_s": compile_s,
        "modules_compiled": r["modules_compiled"], "load_s": r["load_seconds"],
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robot", default="g1", choices=list(ROBOTS))
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--frames", type=int, default=16)
    parser.add_argument("--budgets", nargs="+", type=int, default=[0, 49152, 16384],
                        help="bytes of shared memory per block; 0: the device's own")
    parser.add_argument("--device", default=None)
    parser.add_argument("--check", type=int, default=2)
    parser.add_argument("--time-limit", type=float, default=None, help="seconds: start no new row after this")
    parser.add_argument("--out", default=str(ROOT / "bench" / "results" / "split_factor"))
    args = parser.parse_args(argv)

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from newton_branch.apps.robots import load_robot

    device = args.device or ("cuda:0" if wp.is_cuda_available() else "cpu")
    robot = load_robot(args.robot, device=device).articulation
    rows = []
    started = time.perf_counter()
    for budget in args.budgets:
        for kind in ("cooperative", "fused"):
            for specialize in (False, True):
                if args.time_limit is not None and time.perf_counter() - started > args.time_limit:
                    print(f"time limit reached: skipping {kind} specialize={specialize} budget {budget}", flush=True)
                    continue
                r = row(robot, args.batch, args.frames, kind, specialize, budget or None, device, args.check)
                r["robot"] = args.robot
                rows.append(r)
                print(f"{kind:11s} specialize={specialize!s:5s} budget {r['shared_memory_budget']:6d} B: split {r['split_classes']} "
                      f"{r['shared_memory_bytes_per_block']} B/block (Warp: {r['shared_memory_bytes_per_block_compiled']}) "
                      f"oracle {r['oracle_rel_err']:.2e} rerun identical {r['bit_identical_rerun']} "
                      f"{'' if r['ms'] is None else f'{r[chr(109) + chr(115)]:.3f} ms'} compile {r['compile_s']:.1f} s", flush=True)
    out = Path(args.out)
    result = {"benchmark": "split_factor", "machine": machine_info(device), "rows": rows,
              "protocol": "linearize + factor + solve, CUDA graph: 3 warm + 20 timed replays, median; "
                          "oracle: float64 dense solve of the same problem; rerun: same inputs, NaN-poisoned outputs"}
    write_json(out / "split_factor.json", result, indent=2)
    print(f"wrote {out / 'split_factor.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
