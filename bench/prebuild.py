"""Compile the CUDA modules of ``bench/ik.py`` ahead of time, on a machine without a GPU.

Cold CUDA compiles dominate a short GPU session: Newton's tiled LM solve takes 80-90 s per robot,
each plan-specialised BRANCH module 8-14 s. This script records which Warp modules (and block sizes)
the IK benchmark's rows launch, without running any kernel, then compiles each one for one CUDA
architecture with NVRTC (``sm_90`` by default: H100 and H200) into a kernel-cache directory and
packs it as ``.tar.gz`` (CUBIN only; LTO intermediates left out). On the GPU machine, unpack it and
point ``WARP_CACHE_PATH`` at it: modules whose hash matches load warm; anything else compiles as
usual, so a stale cache costs time, never correctness.

Usage:
    python bench/prebuild.py --robots g1 h1 --out .gpu/cache.tgz
    python bench/prebuild.py --robots fr3 --trajectory --frames 128 --timings FILE.json   # bench/trajectory.py's modules
    python bench/prebuild.py --contact --timings FILE.json   # bench/contact.py's modules (SolverSteel and SolverSteelBranch)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tarfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench import ik as bench_ik
from bench import solve_map as bench_map
from bench.common import ROOT, write_json
from newton_branch.tuning import configs

DEFAULT_BLOCK_DIM = 256  # wp.launch's block size when none is given (a module's hash depends on it)


@contextlib.contextmanager
def recorded_launches(found: dict):
    """Record ``(module, block_dim)`` of every launch and module load inside the block, running none.
    ``found`` maps ``(id(module), block_dim)`` to the module."""
    import warp as wp
    from warp._src import context as wpc

    real_launch, real_tiled, real_load = wpc.launch, wpc.launch_tiled, wpc.Module.load

    def block(module, block_dim):  # the CPU runs block_dim 1 where CUDA takes the module's default
        return block_dim if block_dim not in (None, 1) else module.options.get("block_dim", DEFAULT_BLOCK_DIM)

    def launch(kernel, *args, block_dim=None, **kwargs):  # wp.launch and wp.launch_tiled: the block size as asked
        found[id(kernel.module), block(kernel.module, block_dim)] = kernel.module

    def load(self, device=None, block_dim=None, *args, **kwargs):
        found[id(self), block(self, block_dim)] = self

    class NoGradients(dict):  # a tape that recorded no launch has no gradients: zeros where one is read
        def __missing__(self, a):
            return wp.zeros(a.shape, dtype=a.dtype, device=a.device)

    real_backward = wp.Tape.backward

    def backward(self, *args, **kwargs):  # Newton's autodiff Jacobians read tape.gradients after backward
        real_backward(self, *args, **kwargs)
        self.gradients = NoGradients(self.gradients)

    wpc.launch = wp.launch = launch
    wpc.launch_tiled = wp.launch_tiled = launch
    wpc.Module.load = load
    wp.Tape.backward = backward
    try:
        yield
    finally:
        wpc.launch = wp.launch = real_launch
        wpc.launch_tiled = wp.launch_tiled = real_tiled
        wpc.Module.load = real_load
        wp.Tape.backward = real_backward


def modules_of_rows(robots, names, batch: int, args=None, owners: dict | None = None) -> dict:
    """Every module (with its block size) that native and each branch configuration launch in a
    multi-start solve of ``batch`` problems on each robot under native and each configuration of ``names``
    (``args``: ``bench/ik.py``'s ``--collision`` and ``--native-jacobian``). ``owners``, if given, receives
    per ``(robot, configuration)`` the keys of every module it launches."""
    import warp as wp

    from newton_branch import assets, registry
    from newton_branch.adapters import ik
    from newton_branch.apps.problems import default_end_effectors
    from newton_branch.apps.robots import load_robot

    found = {}
    for name in robots:
        ee = assets.entry(name).end_effectors
        loaded = load_robot(name, device="cpu")
        model, robot = loaded.model, loaded.articulation
        bodies = [robot.body_index(n) for n in ee] if ee else list(default_end_effectors(robot))
        q_nom, _, pos, rot = bench_ik.make_targets(model, robot, bodies, batch, 0, 0.3)
        for config in ["native", *names]:
            opts = {}
            solver = "native"
            if config != "native":
                solver = "branch"
                opts = {**configs.parse(config).solver_options(), "compile": "wait"}  # its modules recorded here, not a quick one's
            before = len(found)
            used = {}
            with recorded_launches(used):
                objectives = ik.make_objectives(model, bodies, pos, rot) + bench_ik.extra_objectives(model, args)
                mode = getattr(args, "native_jacobian", "analytic") if solver == "native" else "analytic"
                ms = registry.get("ik", solver)(model, batch, objectives, n_seeds=bench_ik.STARTS, sampler=ik.PROTOCOL,
                                                jacobian_mode=mode, **opts)
                q = wp.array(q_nom, dtype=wp.float32, device="cpu")
                ms.step(q, wp.zeros_like(q), iterations=bench_ik.ITERATIONS)
            if solver == "branch":
                record_solver(used, ms._impl.solver)
            found.update(used)
            if owners is not None:
                owners[name, config] = set(used)
            print(f"{name} {config}: {len(found) - before} new modules", flush=True)
    return found


def record_solver(found: dict, solver) -> None:
    """Every module ``solver`` loads on CUDA (``Solver.kernels(cuda=True)``; a module only the CPU loads,
    as the plan-specialised instance blocks' sequential driver, is dropped from ``found``), at the block
    size CUDA loads it at (``Driver.block_dim_of(module, cuda=True)``: the table-driven LANES module at its
    schedule's ``k x width``, the others at their own ``block_dim``), where a CPU recording saw each at 1
    or Warp's default."""
    cpu_only = {id(k.module) for k in solver.kernels(cuda=False)} - {id(k.module) for k in solver.kernels(cuda=True)}
    for key in [key for key in found if key[0] in cpu_only]:  # the CPU's own variant (instance blocks' sequential driver)
        found.pop(key)
    for kernel in solver.kernels(cuda=True):
        module = kernel.module
        own = module.options.get("block_dim", DEFAULT_BLOCK_DIM)
        block_dim = solver.driver.block_dim_of(module, cuda=True)
        if block_dim is not None and block_dim != own:  # launched at another block size than its own: not at its own
            found.pop((id(module), own), None)
        found[id(module), block_dim or own] = module


def modules_of_trajectory(robots, names, frames, problems: int, owners: dict | None = None) -> dict:
    """Every module (with its block size) that ``bench/trajectory.py``'s rows launch: one solve of the
    trajectory task per robot and horizon under native ``TrajectoryIKDense`` and each configuration of
    ``names`` (``TIME/SCHEDULE@BLOCK_DIM``). ``owners`` receives per ``("<robot> T=<T>", configuration)``
    the keys of every module it launches."""
    import trajectory as bench_traj
    import warp as wp

    from newton_branch import registry
    from newton_branch.apps import trajectories

    found = {}
    for name in robots:
        for T in frames:
            prep = trajectories.prepare(bench_traj.task_of(name, T, problems), "cpu")
            objectives = trajectories.objectives(prep)
            for config in ["native", *names]:
                solver_name, opts = ("native", {}) if config == "native" else ("branch", {**bench_traj.parse_config(config), "compile": "wait"})
                before = len(found)
                used = {}
                with recorded_launches(used):
                    opt = registry.get("trajectory", solver_name)(prep.loaded.model, T, objectives, problems, fixed_frames=(0,), **opts)
                    q = wp.array(prep.start, dtype=wp.float32, device="cpu")
                    opt.step(q, wp.zeros_like(q), iterations=1)
                if solver_name == "branch":
                    record_solver(used, opt.solver)
                found.update(used)
                if owners is not None:
                    owners[f"{name} T={T}", config] = set(used)
                print(f"{name} T={T} {config}: {len(found) - before} new modules", flush=True)
    return found


def modules_of_contact(scene_names, names, owners: dict | None = None) -> dict:
    """Every module (with its block size) ``bench/contact.py``'s rows load: per scene (one world: module
    hashes do not depend on B) native ``SolverSteel`` and ``SolverSteelBranch`` under each configuration of
    ``names``, constructed and stepped twice with launches recorded, not run; each branch group's solver
    at its CUDA variants (``record_solver``). Steel's CUDA-only kernels (tiled, fused, sparse paths) are
    chosen on CUDA and are not seen here. ``owners`` receives per ``(scene, configuration)`` the keys of
    every module it loads."""
    import contact as bench_contact

    from newton_branch.apps import worlds

    native = next(r for r in bench_contact.native_rows() if r[0] == "native/auto")  # (name, options, overrides): SolverSteel's defaults
    found = {}
    for scene_name in scene_names:
        robot, boxes = bench_contact.SCENES[scene_name]
        scene = worlds.standing_worlds(robot, 1, boxes=boxes, device="cpu")
        for name, options, overrides in [native, *bench_contact.branch_rows(names)]:  # propagation rows too
            config = "native" if name == native[0] else name.split(" ", 1)[1]
            used = {}
            with recorded_launches(used):
                solver = bench_contact.make_solver(name, scene, options, overrides)
                (s0, s1), control, pipeline, contacts = scene.substep_buffers()
                for _ in range(2):
                    pipeline.collide(s0, contacts)
                    solver.step(s0, s1, control, contacts, bench_contact.DT)
            for group in getattr(solver, "_branch_groups", {}).values():
                record_solver(used, group.solver)
            found.update(used)
            if owners is not None:
                owners[scene_name, config] = set(used)
            print(f"{scene_name} {config}: {len(used)} modules", flush=True)
    return found


def modules_of_solve_map(robots, schedules) -> dict:
    """Every module (with its block size) one cell of ``bench/solve_map.py`` launches per robot, plan
    and schedule (module hashes do not depend on the batch size)."""
    import newton_branch as br
    from newton_branch.apps.robots import load_robot

    found = {}
    for name in robots:
        robot = load_robot(name, device="cpu").articulation
        for plan_name in bench_map.PLANS:
            for schedule in schedules:
                before = len(found)
                prob, u, out = bench_map.make_problem(robot, 1, "cpu")
                plan = br.plan(prob, getattr(br.order, plan_name)(u))
                config = bench_map.configuration(plan_name, schedule)
                sched = getattr(br.Schedule, config.schedule)(plan)
                with recorded_launches(found):
                    solver = br.compile(plan, sched, device="cpu", specialize=config.specialize)
                    solver.linearize()
                    solver.step().dofs(u, out=out)
                record_solver(found, solver)
                print(f"{name} {plan_name}/{schedule}: {len(found) - before} new modules", flush=True)
    return found


def compile_all(found: dict, arch: int, cache_dir: str) -> list[dict]:
    import warp as wp

    wp.config.kernel_cache_dir = cache_dir
    records = []
    for (_, bd), module in sorted(found.items(), key=lambda kv: (kv[1].name, kv[0][1])):
        t0 = time.perf_counter()
        print(f"  compiling {module.name} (block_dim {bd})", flush=True)
        options = module.resolve_options(wp.config, block_dim=bd)
        compiled = module._compile(None, None, output_arch=arch, use_ptx=False, options=options)  # private Warp API
        records.append({"module": module.name, "block_dim": bd, "seconds": time.perf_counter() - t0, "compiled": bool(compiled),
                        "dir": module.get_module_identifier(block_dim=bd)})
        print(f"  sm_{arch} {module.name} (block_dim {bd}): {records[-1]['seconds']:.1f} s", flush=True)
    return records


def write_timings(path: Path, owners: dict, found: dict, records: list[dict], args) -> None:
    """``path``: per (robot, configuration) the modules it launches beyond native's and the seconds their
    cold compile took (``compile_all``'s records, in the order compiled), the largest first."""
    import datetime

    import warp as wp

    seconds = {}  # module key -> seconds
    for key, module in found.items():
        rec = next(r for r in records if r["module"] == module.name and r["block_dim"] == key[1])
        seconds[key] = (rec["seconds"], rec["compiled"], module.name)
    rows = []
    for (robot, config), keys in owners.items():
        if config == "native":
            continue
        own = keys - owners[robot, "native"]
        rows.append({"robot": robot, "config": config, "cold_compile_s": sum(seconds[k][0] for k in own),
                     "modules": sorted(({"module": seconds[k][2], "block_dim": k[1], "seconds": seconds[k][0], "compiled": seconds[k][1]}
                                        for k in own), key=lambda m: -m["seconds"])})
    native = {robot: sum(seconds[k][0] for k in keys) for (robot, config), keys in owners.items() if config == "native"}
    rows.sort(key=lambda r: -r["cold_compile_s"])
    out = {"benchmark": "bench/prebuild.py --timings: cold NVRTC compiles per configuration", "arch": f"sm_{args.arch}",
           "machine": {"cpu": os.cpu_count(), "platform": sys.platform}, "versions": {"warp": wp.config.version},
           "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"), "native_s": native, "rows": rows}
    write_json(path, out)
    for r in rows:
        print(f"  {r['robot']:10} {r['config']:36} {r['cold_compile_s']:7.1f} s cold ({len(r['modules'])} modules beyond native's)")
    print(f"wrote {path}")


def pack(cache_dir: str, out: Path, entries=None) -> int:
    """``out``: the cache's module directories (CUBIN, meta, source; ``entries`` only, if given),
    without LTO intermediates."""
    out.parent.mkdir(parents=True, exist_ok=True)
    with tarfile.open(out, "w:gz") as tar:
        for entry in sorted(entries if entries is not None else os.listdir(cache_dir)):
            if entry != "lto":
                tar.add(os.path.join(cache_dir, entry), arcname=entry)
    return out.stat().st_size


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(bench_ik.ROBOTS),
                        help=f"{', '.join(bench_ik.ROBOTS)}; with --trajectory also NAME:fixed (root welded, bench/trajectory.py)")
    parser.add_argument("--configs", nargs="+", type=lambda name: bench_ik.config_name(name, allow_auto=False),
                        default=["tree/serial+specialize", "tree/levels"],
                        help="branch configurations (plan/schedule[+specialize][@block_dim]); 'auto' is resolved on the GPU, name its pick")
    parser.add_argument("--solve-map", nargs="*", default=None, choices=list(bench_map.SCHEDULES), type=bench_map.schedule_name, metavar="SCHEDULE",
                        help="the modules of bench/solve_map.py's cells instead (these schedules; none given: its 16 candidates)")
    parser.add_argument("--trajectory", nargs="*", default=None, metavar="CONFIG",
                        help="the modules of bench/trajectory.py's rows instead: native and these TIME/SCHEDULE@BLOCK_DIM "
                             "configurations (none given: its 8)")
    parser.add_argument("--frames", nargs="+", type=int, default=[128], metavar="T", help="--trajectory: horizons (default 128)")
    parser.add_argument("--contact", nargs="*", default=None, metavar="CONFIG",
                        help="the modules of bench/contact.py's rows instead: native SolverSteel and SolverSteelBranch under these "
                             "configurations (none given: its 4), on its scenes (--robots is ignored)")
    parser.add_argument("--collision", action="store_true", help="as bench/ik.py --collision")
    parser.add_argument("--native-jacobian", default="analytic", choices=("analytic", "autodiff", "mixed"), help="as bench/ik.py")
    parser.add_argument("--arch", type=int, default=90, help="CUDA SM architecture (90: H100, H200)")
    parser.add_argument("--batch", type=int, default=1, help="problems per solve while recording (module hashes do not depend on it)")
    parser.add_argument("--out", default=str(ROOT / ".gpu" / "kernel-cache.tgz"))
    parser.add_argument("--build-dir", default=str(ROOT / ".gpu" / "kernel-build"),
                        help="kernel cache compiled into (kept: unchanged modules are not compiled again)")
    parser.add_argument("--timings", default=None, metavar="FILE.json",
                        help="write per robot and configuration the cold compile seconds of the modules it adds to native's "
                             "(use a fresh --build-dir: a module found there counts its load, not its compile)")
    args = parser.parse_args(argv)
    for name in args.robots:
        if args.trajectory is not None:
            import trajectory as bench_traj

            try:
                name = bench_traj.robot_spec(name)[0]
            except ValueError as exc:
                parser.error(str(exc))
        if name not in bench_ik.ROBOTS:
            parser.error(f"--robots {name!r}: choose from {', '.join(bench_ik.ROBOTS)} (NAME:fixed with --trajectory only)")

    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    if args.timings and args.solve_map is not None:
        parser.error("--timings times bench/ik.py's configurations; leave out --solve-map")
    if args.solve_map is not None:
        found = modules_of_solve_map(args.robots, args.solve_map or list(bench_map.CANDIDATES))
    elif args.contact is not None:
        import contact as bench_contact

        owners = {}
        found = modules_of_contact(list(bench_contact.SCENES), args.contact or list(bench_contact.CONFIGS), owners)
    elif args.trajectory is not None:
        import trajectory as bench_traj

        owners = {}
        found = modules_of_trajectory(args.robots, args.trajectory or list(bench_traj.CONFIGS), args.frames, args.batch, owners)
    else:
        owners = {}
        found = modules_of_rows(args.robots, args.configs, args.batch, args, owners)
    os.makedirs(args.build_dir, exist_ok=True)
    records = compile_all(found, args.arch, args.build_dir)
    if args.timings and args.solve_map is None:
        write_timings(Path(args.timings), owners, found, records, args)
    size = pack(args.build_dir, Path(args.out), sorted({r["dir"] for r in records}))
    total = sum(r["seconds"] for r in records)
    print(f"{sum(r['compiled'] for r in records)} of {len(records)} modules compiled (the rest were in --build-dir);", end=" ")
    print(f"{len(records)} modules for sm_{args.arch} in {total:.0f} s -> {args.out} ({size / 2**20:.1f} MiB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
