"""The trajectory linear-solve gate of one cell over every problem, beside each system's float32 floor
(issue 26: why a cell fails the residual criterion).

Per solver (native ``TrajectoryIKDense`` and each ``--configs`` branch configuration) one eager solve of the
``bench/trajectory.py`` task, then ``verify.trajectory.of_solver`` on its last iteration over ``--gated``
problems (default all; the sweep gates 32): relative residual, step error, worst problem, and
``float32_floor``, the relative residual of the float64 step rounded to float32. A worst problem whose floor
is above ``RESIDUAL_TOL`` fails the residual criterion for every float32 solver: conditioning, not an error.
No timing (``bench/trajectory.py`` times). Writes ``DIR/linear_gate.json``.

    python bench/linear_gate.py --robots ur10 --problems 256 --frames 128 --configs cyclic/cooperative@64 --out DIR
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import log, machine_info, write_json
from bench.trajectory import parse_config, task_of
from newton_branch.verify import trajectory as verify_trajectory


def gate_row(prep, solver: str, options: dict, gated: int | None) -> dict:
    """One eager solve of ``prep`` by the registry's ``solver`` and its linear gate over ``gated`` problems."""
    import warp as wp

    from newton_branch.apps import trajectories

    prep = prep.with_solver(solver, options)
    s, q_in, out = trajectories.build(prep)
    model = prep.loaded.model
    t0 = time.perf_counter()
    s.step(q_in, out, iterations=prep.task.iterations)
    wp.synchronize_device(model.device)
    seconds = time.perf_counter() - t0
    return {"seconds": seconds, "linear_gate": verify_trajectory.of_solver(s, limit=gated or s.n_problems)}


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=["ur10"])
    parser.add_argument("--problems", type=int, default=256)
    parser.add_argument("--frames", type=int, default=128)
    parser.add_argument("--configs", nargs="*", default=["cyclic/cooperative@64"])
    parser.add_argument("--gated", type=int, default=None, help="problems gated per row (default: all)")
    parser.add_argument("--iterations", type=int, default=32)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default=None)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    options = {c: parse_config(c) for c in args.configs}  # a clear error before any launch
    import warp as wp

    from newton_branch.apps import trajectories

    device = wp.get_device(args.device)
    rows = []
    for robot in args.robots:
        prep = trajectories.prepare(task_of(robot, args.frames, args.problems, args.seed, args.iterations), str(device))
        for name, (solver, opts) in {"native": ("native", {}), **{c: ("branch", o) for c, o in options.items()}}.items():
            row = {"robot": robot, "B": args.problems, "T": args.frames, "config": name, **gate_row(prep, solver, opts, args.gated)}
            g = row["linear_gate"]
            log(f"{robot} B={args.problems} T={args.frames} {name:24s} relative residual {g['relative_residual']:.3g} "
                f"(float32 floor {g['float32_floor']['worst_problem']:.3g} at problem {g['worst_problem']}), step error "
                f"{g['step_error']:.3g}: {'passed' if g['passed'] else 'FAILED'}")
            rows.append(row)
    result = {"benchmark": "linear_gate", "machine": machine_info(device), "iterations": args.iterations,
              "tolerances": {"relative_residual": verify_trajectory.RESIDUAL_TOL, "step_error": verify_trajectory.STEP_TOL}, "rows": rows}
    write_json(args.out / "linear_gate.json", result)
    log(f"wrote {args.out / 'linear_gate.json'}")
    return result


if __name__ == "__main__":
    main()
