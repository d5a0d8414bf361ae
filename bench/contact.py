"""Articulated contact response in Newton's SolverSteel (paper Sec. V, Table III): SolverSteelBranch vs native.

Per scene x batch size B (B worlds, ``apps.worlds.standing_worlds``) one collision + solver substep is timed
per row: ``native/dense`` (Steel pinned to its dense path: the plan branch replaces, and the gate's reference),
``native/auto``, ``native/propagation`` and ``native/propagation+cached``, ``branch <config>`` per ``--configs``
(default ``dense/levels``, ``dense/serial+specialize``, ``tree/levels``, ``tree/serial+specialize``, ``tree/fused``) and ``branch <config>
propagation`` per tree one, under the protocol (a CUDA graph of two substeps, 3 warm + 20 timed replays, median
halved; eager on the CPU), with its kernel launches per solver step (``count_launches``). Every row is gated against a fresh ``native/dense`` (propagation rows: native under
propagation) over five substeps from the same state (``verify.contact``); ``contact.json`` and ``.png`` in ``--out``.

Usage::

    python bench/contact.py --out bench/results/<gpu>
    python bench/contact.py --merge /tmp/part1/contact.json /tmp/part2/contact.json --out bench/results/<gpu>/contact
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import kernel_profile, latest_rows, machine_info, profile_line, pyplot, read_parts, require_one_machine, save_figure, write_json

# robot, free boxes per world: the smoke scene (one box: Steel's paired / local solves own those worlds on CUDA),
# the ANYmal and the G1 standing, and a cube pile (the ANYmal with eight boxes beside it: no paired or local solve)
SCENES = {"smoke": ("quadruped.urdf", 1), "anymal": ("anymal", 0), "g1": ("g1", 0), "cubes": ("anymal", 8)}
BATCHES = (1, 16, 64, 256, 1024, 4096, 16384)
CONFIGS = ("dense/levels", "dense/serial+specialize", "tree/levels", "tree/serial+specialize", "tree/fused")
DT = 1.0 / 200.0
WARM, TIMED, GATE_SUBSTEPS = 3, 20, 5
ROWS = 64  # articulation_constraint_max (the standing feet need more than Steel's default 32)


PROPAGATION = {"articulated_contact_response": "propagation", "propagation_cached_response": False}


def native_rows():
    """``(name, constructor options, kernel overrides)`` of the native rows."""
    from newton_branch.adapters.contact import _newton

    return [("native/dense", {}, dict(_newton.DENSE_PATH)),
            ("native/auto", {}, {}),
            ("native/propagation", dict(PROPAGATION), {}),
            ("native/propagation+cached", {**PROPAGATION, "propagation_cached_response": True}, {})]


def branch_rows(configs_: list) -> list:
    """``(name, options, overrides)`` of the branch rows: each configuration, then each tree one under propagation."""
    rows = [(f"branch {c}", {}, {}) for c in configs_]
    return rows + [(f"branch {c} propagation", dict(PROPAGATION), {}) for c in configs_ if c.startswith("tree/")]


def reference_of(name: str) -> tuple[dict, dict]:
    """The native solver a row is gated against: Steel pinned to its dense path, under the row's response."""
    from newton_branch.adapters.contact import _newton

    return (dict(PROPAGATION) if name.endswith(" propagation") else {}), dict(_newton.DENSE_PATH)


def make_solver(name: str, scene, options: dict, overrides: dict):
    from newton_branch import registry
    from newton_branch.adapters.contact import _newton
    from newton_branch.tuning import configs

    kind = "native" if name.startswith("native") else "branch"
    extra = {}
    if kind == "branch":
        extra = configs.parse(name.split(" ")[1]).solver_options()
    with _newton.kernel_overrides(overrides):
        return registry.get("contact", kind)(scene.model, articulation_constraint_max=ROWS, **options, **extra)


def substep_pair(solver, scene):
    """Two collision + solver substeps ``s0 -> s1 -> s0`` on the scene's buffers (a callable): what is
    captured and timed, and what ``--profile`` records."""
    (s0, s1), control, pipeline, contacts = scene.substep_buffers()

    def pair():
        pipeline.collide(s0, contacts)
        solver.step(s0, s1, control, contacts, DT)
        pipeline.collide(s1, contacts)
        solver.step(s1, s0, control, contacts, DT)

    return pair


def time_substeps(solver, scene, device) -> dict:
    """Median seconds per collision + solver substep (graph replays on CUDA, eager on the CPU)."""
    import warp as wp

    pair = substep_pair(solver, scene)

    t = time.perf_counter()
    pair()  # the eager call before capture
    wp.synchronize_device(device)
    first = time.perf_counter() - t
    run = pair
    graph = wp.get_device(device).is_cuda
    if graph:
        with wp.ScopedCapture(device=device) as capture:
            pair()
        run = lambda: wp.capture_launch(capture.graph)  # noqa: E731
    for _ in range(WARM):
        run()
    wp.synchronize_device(device)
    times = []
    for _ in range(TIMED):
        t = time.perf_counter()
        run()
        wp.synchronize_device(device)
        times.append(time.perf_counter() - t)
    return {"seconds_per_substep": statistics.median(times) / 2.0, "first_pair_seconds": first, "cuda_graph": graph}


def gate_row(name: str, scene, reference, options=None, overrides=None, deterministic: bool = False) -> dict:
    """Five substeps of this row next to a fresh native ``reference`` (``(options, overrides)``, ``reference_of``)
    from the same states (``gate.lockstep``): a branch row, or ``native/dense`` itself (two ``SolverSteel``
    instances: the gate's own check). ``deterministic``: both with Steel's ordered row reservation, on the contacts
    of a deterministic collision pipeline (the rows in the same slots: the impulses gated too)."""
    import warp as wp

    from newton_branch.verify import contact as gate

    mode = {"deterministic": wp.DeterministicMode.RUN_TO_RUN} if deterministic else {}
    native = make_solver("native/dense", scene, {**reference[0], **mode}, reference[1])
    ours = make_solver(name, scene, {**(options or {}), **mode}, overrides or {})
    passed, reason, worst = gate.verdict(gate.lockstep(native, ours, scene, GATE_SUBSTEPS, DT, deterministic=deterministic))
    out = {"passed": passed, "worst_relative_difference": worst, "reason": reason, "deterministic": deterministic}
    if name.startswith("branch"):
        out.update(replaced_sizes=ours.replaced, native_sizes={str(s): r for s, r in ours.native_groups.items()})
    return out


def gates(name: str, scene, reference, options, overrides, device) -> dict:
    """The row's gate with Steel's default (atomic, on CUDA unordered) row reservation, and on CUDA also
    with both solvers ordered (``gate_run_to_run``)."""
    import warp as wp

    out = {"gate": gate_row(name, scene, reference, options, overrides)}
    if wp.get_device(device).is_cuda:
        out["gate_run_to_run"] = gate_row(name, scene, reference, options, overrides, deterministic=True)
    return out


def count_launches(solver, scene) -> dict:
    """Kernel launches (``wp.launch`` and ``wp.launch_tiled``, by kernel) of one solver step after a collision,
    on any device (the CPU count of the issue tables): ``{"launches", "kernels": {name: calls}}``."""
    import warp as wp

    (s0, s1), control, pipeline, contacts = scene.substep_buffers()
    pipeline.collide(s0, contacts)
    solver.step(s0, s1, control, contacts, DT)  # the first step builds what later steps reuse
    pipeline.collide(s1, contacts)
    kernels, real = {}, (wp.launch, wp.launch_tiled)

    def counted(launch):
        def call(kernel, *args, **kwargs):
            name = getattr(kernel, "key", str(kernel))
            kernels[name] = kernels.get(name, 0) + 1
            return launch(kernel, *args, **kwargs)
        return call

    wp.launch, wp.launch_tiled = counted(real[0]), counted(real[1])
    try:
        solver.step(s1, s0, control, contacts, DT)
    finally:
        wp.launch, wp.launch_tiled = real
    return {"launches": sum(kernels.values()), "kernels": kernels}


def profile_substep(solver, scene, device) -> dict:
    """``--profile``: GPU time per kernel of one substep (``bench.common.kernel_profile`` of an eager pair)."""
    return {**kernel_profile(substep_pair(solver, scene), device, top=16, repeats=2), "per": "substep"}


def run_cell(scene_name: str, B: int, configs_: list, device, deadline: float, log, profile: bool = False) -> list:
    import warp as wp

    from newton_branch.apps import worlds

    robot, boxes = SCENES[scene_name]
    scene = worlds.standing_worlds(robot, B, boxes=boxes, device=device)
    rows = []
    reference = None
    for name, options, overrides in native_rows() + branch_rows(configs_):
        if time.time() > deadline:
            log(f"  time limit reached before {name}")
            break
        t = time.perf_counter()
        try:
            solver = make_solver(name, scene, options, overrides)
        except (NotImplementedError, ValueError) as e:
            rows.append({"scene": scene_name, "B": B, "row": name, "error": str(e)})
            log(f"  {name:32s} refused: {e}")
            continue
        construct = time.perf_counter() - t
        row = {"scene": scene_name, "B": B, "row": name, "construct_seconds": construct, **time_substeps(solver, scene, device)}
        row["launches_per_step"] = count_launches(solver, scene)
        if profile and wp.get_device(device).is_cuda:
            row["profile"] = profile_substep(solver, scene, device)
            log(f"  {name:32s} profile: {profile_line(row['profile'])}")
        if name == "native/dense":
            reference = (options, overrides)
            row.update(gates(name, scene, reference, options, overrides, device))  # native against native
        elif name.startswith("branch") and reference is not None:
            row.update(gates(name, scene, reference_of(name), options, overrides, device))
            row["report"] = {k: v for k, v in solver.report().items() if k != "solvers"}
        rows.append(row)
        verdicts = [f"{key} {'ok' if row[key]['passed'] else 'FAILED: ' + row[key]['reason']}" for key in ("gate", "gate_run_to_run") if key in row]
        log(f"  {name:32s} {row['seconds_per_substep'] * 1e3:9.3f} ms/substep  ({B / row['seconds_per_substep']:,.0f} world-substeps/s)  "
            f"{row['launches_per_step']['launches']} launches/step  " + "  ".join(verdicts))
    dense = next((r for r in rows if r["row"] == "native/dense" and "seconds_per_substep" in r), None)
    for r in rows:
        if dense is not None and "seconds_per_substep" in r:
            r["ratio_to_native_dense"] = dense["seconds_per_substep"] / r["seconds_per_substep"]
    return rows


def plot(result: dict, path: Path) -> None:
    plt = pyplot()
    scenes = sorted({r["scene"] for r in result["rows"]})
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.5 * len(scenes), 4.2), squeeze=False)
    for ax, scene in zip(axes[0], scenes):
        rows = [r for r in result["rows"] if r["scene"] == scene and "seconds_per_substep" in r]
        for name in dict.fromkeys(r["row"] for r in rows):
            pts = sorted((r["B"], r["B"] / r["seconds_per_substep"], r.get("gate", {}).get("passed", True)) for r in rows if r["row"] == name)
            style = "--" if name.startswith("native") else "-"
            ax.plot([p[0] for p in pts], [p[1] for p in pts], style, marker="o", label=name)
            for B, y, ok in pts:
                if not ok:
                    ax.plot([B], [y], "x", color="red", markersize=10)
        ax.set_xscale("log")
        ax.set_yscale("log")
        batches = sorted({r["B"] for r in rows})
        ax.set_xticks(batches, [str(b) for b in batches])
        ax.minorticks_off()
        ax.set_xlabel("worlds B")
        ax.set_ylabel("world-substeps per second")
        ax.set_title(f"{scene} ({result['machine'].get('gpu') or result['machine']['device']})")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    save_figure(fig, path, dpi=120)


def merge(paths, out: Path) -> dict:
    """``--merge``: one result of the rows of several runs on one machine (a sweep split into calls of a
    few minutes); a cell measured twice keeps the later file's rows."""
    parts = read_parts(paths)
    require_one_machine(parts, keys=("gpu", "driver", "device"))
    rows = latest_rows(parts, key=lambda r: (r["scene"], r["B"], r["row"]))
    result = {**parts[0], "machine": parts[-1]["machine"], "rows": list(rows.values()), "merged_from": [str(f) for f in paths],
              "skipped": [c for d in parts for c in d.get("skipped", []) if not any((r["scene"], r["B"]) == (c["scene"], c["B"]) for r in rows.values())]}
    write_json(out / "contact.json", result)
    plot(result, out / "contact.png")
    print(f"{len(rows)} rows from {len(paths)} files -> {out / 'contact.json'}")
    return result


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=[s for s in SCENES if s != "smoke"], choices=list(SCENES),
                        help="default: the three benchmark scenes (anymal, g1, cubes); smoke: the bundled quadruped")
    parser.add_argument("--batches", nargs="+", type=int, default=list(BATCHES))
    parser.add_argument("--configs", nargs="*", default=list(CONFIGS),
                        help="branch configurations (newton_branch.tuning.configs names); none: the native rows only")
    parser.add_argument("--device", default=None, help="Warp device (default: Warp's default)")
    parser.add_argument("--time-limit", type=float, default=None, help="seconds; cells after it are skipped (the JSON says so)")
    parser.add_argument("--profile", action="store_true", help="CUDA: add each row's GPU time per kernel of one substep")
    parser.add_argument("--merge", nargs="+", type=Path, default=None, metavar="RUN.json", help="join runs of one machine into --out")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    if args.merge:
        return merge(args.merge, args.out)
    bad = [b for b in args.batches if b < 1]
    if bad:
        parser.error(f"--batches: {bad} are not batch sizes; give B >= 1 worlds")
    from newton_branch.tuning import configs

    for c in args.configs:
        configs.parse(c)  # a clear error before any launch
    import warp as wp

    device = wp.get_device(args.device)
    deadline = time.time() + (args.time_limit or float("inf"))
    result = {"machine": machine_info(device), "protocol": {"warm": WARM, "timed": TIMED, "gate_substeps": GATE_SUBSTEPS, "dt": DT,
                                                              "articulation_constraint_max": ROWS}, "rows": [], "skipped": []}
    for scene in args.scenes:
        for B in args.batches:
            if time.time() > deadline:
                result["skipped"].append({"scene": scene, "B": B})
                continue
            print(f"{scene} B={B}", flush=True)
            result["rows"] += run_cell(scene, B, args.configs, device, deadline, lambda m: print(m, flush=True), args.profile)
    write_json(args.out / "contact.json", result)
    plot(result, args.out / "contact.png")
    print(f"wrote {args.out / 'contact.json'} and {args.out / 'contact.png'}")
    return result


if __name__ == "__main__":
    main()
