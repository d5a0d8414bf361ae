"""Single-frame multi-start IK at matched accuracy (paper Sec. V-A, Fig. 5 (a)-(g)): BRANCH vs native.

Per robot x batch B: B forward-kinematics targets of a perturbed nominal pose (fixed seed), 17 starts per
problem, 24 LM iterations each, the best start kept by cost. Rows: ``native`` (Newton's ``IKOptimizerLM``, the
cell's reference), ``branch`` per ``--configs`` name (``tuning.configs``, or ``auto``: the row records what
it chose and why), native twins (``native:autodiff``), ``pk`` (``--with-pk``). Each row: construction and
first call timed apart (cold or warm kernel cache), then the whole solve as a CUDA graph, 3 warm + 20 timed
replays, the median (the CPU: eager calls); every row gated against native (``verify.ik.gate``). Writes
``ik.json`` and ``ik.png`` under ``--out``; bench/README.md, "ik.py", has the protocol in full.

    python bench/ik.py --out bench/results/<gpu> --with-pk
    python bench/ik.py --robots ur10 fr3 --batches 1 16 256 --time-limit 420 --out /tmp/part1
    python bench/ik.py --merge /tmp/part1/ik.json /tmp/part2/ik.json --out bench/results/<gpu>
    python bench/ik.py --device cpu --robots ur10 --batches 1 4 --out /tmp/ikbench   # smoke run
"""

from __future__ import annotations

import argparse
import functools
import gc
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench import pk_baseline
from bench.common import RESULTS, kernel_profile, latest_rows, load_script, log, machine_info, profile_line, pyplot, read_parts, save_figure, write_json
from bench.pk_baseline import pk_applicable, pk_available, pk_row
from newton_branch.tuning import configs
from newton_branch.tuning.configs import AUTO  # the row of order/schedule "auto": the tuning cache's winner, else the cost model's pick
from newton_branch.verify import ik as verify_ik

# the paper's seven robots from the project's one robot table (newton_branch.assets.ROBOTS: file, free root,
# end-effectors). pytorch_kinematics applies where the root is fixed and there is one end-effector.
ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")
BATCHES = (1, 16, 256, 1024, 4096, 16384)
STARTS = 17
ITERATIONS = 24
TILE_CONFIGS = tuple(f"{p}/{s}{v}" for p in ("tree", "dense") for s in ("cooperative", "fused") for v in ("", "+specialize"))
# the default rows: every plan x THREAD/LANES schedule, the specialised serial and instance-blocks schedules, and
# tree/fused+specialize (bench/results/h100/solve_map.json: it wins single solves at B=1 on five of the seven robots)
CONFIGS = ("tree/serial", "tree/levels", "tree/paths", "tree/instance_blocks", "dense/serial", "dense/levels", "dense/paths",
           "dense/instance_blocks", "tree/serial+specialize", "tree/instance_blocks+specialize", "tree/fused+specialize")
ALL_CONFIGS = CONFIGS + ("dense/serial+specialize", "dense/instance_blocks+specialize") + tuple(c for c in TILE_CONFIGS if c not in CONFIGS)
PK_VERSION, PK_TOLERANCE, PK_REGULARIZATION = pk_baseline.VERSION, pk_baseline.TOLERANCE, pk_baseline.REGULARIZATION
PK_SETTINGS = {
    "solver": "pytorch_kinematics.PseudoInverseIK (damped least squares)", "max_iterations": ITERATIONS,
    "early_stopping_any_converged": False, "early_stopping_no_improvement": None, "lm_damping": 0.1,
    "lr": 1.0, "line_search": None, "clamp_to_limits": True, "enforce_joint_limits": False, "pos_tolerance": PK_TOLERANCE,
    "rot_tolerance": PK_TOLERANCE, "retry_configs": "the same 17 starts per problem as native/branch (chain dofs only)",
    "selection": "best start by position^2 + rotation^2 (its own error; the matched cost, limit term zero after clamping)",
    "dtype": "float32",
}
TORCH_PACKAGES = {"torch": "torch", "pytorch_kinematics": "pytorch-kinematics"}  # versions in the machine record
SCALAR_JOINTS = ("revolute", "prismatic", "d6")


# -- machine, robots, targets ----------------------------------------------------------------------


def nominal_pose(model) -> np.ndarray:
    """``model.joint_q`` with every limited scalar coordinate clipped into its limits (FR3's zero pose is not)."""
    from newton_branch.adapters import ik

    q = model.joint_q.numpy().astype(np.float32).copy()
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    for d, c in enumerate(ik.dof_coordinates(model)):
        if c >= 0 and hi[d] - lo[d] < 1e5:
            q[c] = np.clip(q[c], lo[d], hi[d])
    return q


def make_targets(model, robot, bodies, B: int, seed: int, spread: float):
    """The paper's targets: FK of the nominal pose with every scalar dof perturbed uniformly by up to
    ``spread`` [rad or m] (clipped to its limits; a free root stays at nominal), fixed seed.

    Returns ``(q_nominal (B, n_coords), q_target (B, n_coords), positions (B, E, 3), rotations (B, E, 4))``."""
    from newton_branch.adapters import ik

    rng = np.random.default_rng(seed)
    nominal = nominal_pose(model)
    q = np.tile(nominal, (B, 1))
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    coord = ik.dof_coordinates(model)
    for b in range(robot.n_bodies):
        if robot.joint_types[b] not in SCALAR_JOINTS:
            continue
        for k in range(robot.dof_width[b]):
            d = robot.dof_start[b] + k
            c = coord[d]
            v = nominal[c] + rng.uniform(-spread, spread, B)
            q[:, c] = np.clip(v, lo[d], hi[d]) if hi[d] - lo[d] < 1e5 else v
    pose = ik.forward_kinematics(model, q)[:, list(bodies)]
    return np.tile(nominal, (B, 1)), q, pose[..., :3].astype(np.float32).copy(), pose[..., 3:].astype(np.float32).copy()


def summarize_metrics(m: dict, costs=None) -> dict:
    """JSON-able quality metrics of ``ik_metrics``: position/rotation error median/p95/max (and RMS),
    joint-limit violation, success at 1 mm / 0.01 rad, and the summed best cost when there is one."""
    out = {}
    for key in ("position", "rotation"):
        e = m.get(f"{key}_error")
        if e is None:
            continue
        e = np.asarray(e, np.float64).reshape(-1)
        out[f"{key}_median"] = float(np.median(e))
        out[f"{key}_p95"] = float(np.percentile(e, 95))
        out[f"{key}_max"] = float(e.max())
        out[f"{key}_rms"] = float(m[f"{key}_rms"])
    out["limit_max"] = float(m["limit_max"])
    out["success_rate"] = float(m["success_rate"])
    if costs is not None:
        out["cost_sum"] = float(np.sum(np.asarray(costs, np.float64)))
        out["cost_max"] = float(np.max(costs))
    return out


# -- Warp rows (native and branch) -----------------------------------------------------------------


def _cache_entries() -> set:
    import warp as wp

    d = wp.config.kernel_cache_dir
    try:
        return set(os.listdir(d)) if d else set()
    except OSError:
        return set()


def unload_modules() -> int:
    """Unload every loaded Warp module, so that the next row loads from Warp's kernel cache (a warm
    load) instead of reusing modules already in memory. Returns how many were unloaded."""
    try:
        from warp._src import context as wpc  # private Warp API
    except ImportError:
        return 0
    n = 0
    for module in list(wpc.user_modules.values()):
        if module.execs:
            module.unload()
            n += 1
    return n


def time_warp(ms, q_in, q_out, device, warm: int, timed: int) -> tuple[list, str]:
    """Milliseconds per whole multi-start solve under the timing protocol (``newton_branch.apps.timing``):
    CUDA-graph replays on a GPU, eager calls on the CPU."""
    from newton_branch.apps import timing

    measured = timing.measure(lambda: ms.step(q_in, q_out, iterations=ITERATIONS), device, warm=warm, timed=timed)
    return list(measured.ms), measured.mode


def warp_row(cell: dict, solver: str, config: str | None, args, device, want_starts: bool = False) -> dict:
    """One native or branch row: construct (compile), eager solve, metrics, timed solves."""
    import warp as wp

    from newton_branch import registry
    from newton_branch.adapters import ik

    model = cell["model"]
    B = cell["B"]
    row = {"solver": solver, "config": config or "native", "B": B}
    opts = {}
    twin_mode = twin_jacobian(config)
    if twin_mode is not None:  # native in another Jacobian mode: the reference's own run-to-run spread
        row["solver"], solver = NATIVE_TWIN, "native"
    if solver == "branch" and config == AUTO:  # what order/schedule "auto" picks: the tuning cache's winner, else the cost model's
        opts["tuning_cache"] = args.tuning_cache
    elif solver == "branch":
        c = configs.parse(config)
        opts = c.solver_options()
        row["plan"], row["schedule"], row["specialize"] = c.order, c.schedule, c.specialize
    objectives = ik.make_objectives(model, cell["links"], cell["positions"], cell["rotations"]) + extra_objectives(model, args)
    before = _cache_entries()
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    # IKSolver's vocabulary, the same call for every solver: the protocol sampler, STARTS seeds; ITERATIONS to step
    jacobian_mode = (twin_mode or getattr(args, "native_jacobian", "analytic")) if solver == "native" else "analytic"
    row["jacobian_mode"] = jacobian_mode
    if solver == "branch":  # the configuration's own compile and first call are measured, not a quick one's
        opts = {"compile": "wait", **opts}
    ms = registry.get("ik", solver)(model, B, objectives, n_seeds=STARTS, sampler=ik.PROTOCOL, rng_seed=args.seed,
                                    jacobian_mode=jacobian_mode, **opts)
    rep = None
    if solver == "branch":
        rep = ms._impl.solver.report()
        if config == AUTO:
            row["plan"], row["schedule"], row["specialize"] = ms.order, ms.schedule_kind, ms.specialize
            row["configuration"] = ms.configuration
        if row["specialize"] and not rep.get("specialized", False):
            raise RuntimeError("specialize=True gave a table-driven solver")
    wp.synchronize_device(device)
    row["compile_s"] = time.perf_counter() - t0
    q_in = wp.array(cell["q_nominal"], dtype=wp.float32, device=device)
    q_out = wp.zeros_like(q_in)
    t0 = time.perf_counter()
    ms.step(q_in, q_out, iterations=ITERATIONS)
    wp.synchronize_device(device)
    row["first_call_s"] = time.perf_counter() - t0
    new = _cache_entries() - before
    row["kernel_cache_new"] = len(new)
    row["compile_state"] = "cold" if new else "warm"
    if rep is not None:
        row.update({k: rep[k] for k in ("modules_compiled", "modules_cached", "load_seconds", "compile_seconds",
                                        "workspace_bytes_per_instance", "specialized") if k in rep})
        row["launches_per_linear_solve"] = rep.get("launches_per_solve", 0) + rep.get("linearize_launches", 0)
    joint_q = q_out.numpy().copy()
    costs = ik.best_costs(ms)
    times, mode = time_warp(ms, q_in, q_out, device, args.warm, args.timed)
    row.update(ms=statistics.median(times), ms_min=min(times), ms_max=max(times), replays=len(times), timing=mode)
    if args.profile and wp.get_device(device).is_cuda:
        row["profile"] = kernel_profile(functools.partial(ms.step, q_in, q_out, iterations=ITERATIONS), device)
        log(f"  profile: {profile_line(row['profile'])}")
    starts = None
    if want_starts:  # the starts of the first solve (the sampler's seed is reset to rng_seed)
        ms.reset()
        ms._sample(q_in)
        starts = ms.joint_q_expanded.numpy().copy().reshape(B, STARTS, -1)
    metrics = ik.ik_metrics(model, joint_q, cell["links"], cell["positions"], cell["rotations"])
    clearance = [o for o in objectives if hasattr(o, "clearances")]
    if clearance:  # collision objectives: the smallest clearance of the solved poses [m], and how many items end below margin - 1 mm
        body_q = ik.forward_kinematics(model, joint_q)
        d = [o.clearances(body_q) for o in clearance]
        row["clearance_min_m"] = float(min(x.min() for x in d))
        row["clearance_violations"] = int(sum(int((x < o.margin - 1e-3).sum()) for x, o in zip(d, clearance)))
    del ms, q_in, q_out, objectives
    return row, metrics, costs, starts


def extra_objectives(model, args) -> list:
    """``--collision``: the self- and world-collision objectives of ``examples/g1_obstacle.py`` (G1 robots)."""
    if not getattr(args, "collision", False):
        return []
    _, selfc, world = load_script("examples/g1_obstacle.py").collision_objectives(model)
    return [selfc, world]


# -- the run ---------------------------------------------------------------------------------------


def _per_problem(g: dict) -> str:
    """`` (worse than native on k of n problems, better on j)`` from a gate entry, or ``""``."""
    pp = g.get("per_problem")
    return f" ({verify_ik.describe_problems(pp)})" if pp else ""


def _fmt(row: dict) -> str:
    g = row.get("gate", {})
    verdict = "ref" if row["solver"] == "native" else ("ok" if g.get("passed") else "GATE FAILED" + _per_problem(g))
    if row.get("error"):
        return f"{row['robot']:9s} B={row['B']:6d} {row['config']:24s} ERROR {row['error'][:160]}"
    m = row.get("metrics", {})
    return (f"{row['robot']:9s} B={row['B']:6d} {row['config']:24s} {row['ms']:10.3f} ms  compile {row.get('compile_s', 0):7.2f} s "
            f"first call {row.get('first_call_s', 0):7.2f} s ({row.get('compile_state', '')})  pos max {m.get('position_max', float('nan')):.2e} m "
            f"rot max {m.get('rotation_max', float('nan')):.2e}  success {m.get('success_rate', float('nan')):.0%}  {verdict}")


def run(args) -> dict:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    import newton_branch as br
    from newton_branch import assets
    from newton_branch.apps.problems import default_end_effectors
    from newton_branch.apps.robots import load_robot

    start = time.perf_counter()
    device = args.device or ("cuda:0" if wp.is_cuda_available() else "cpu")
    is_cuda = wp.get_device(device).is_cuda
    configs = list(args.configs)
    notes = [
        "'+specialize' configurations: IKOptimizerBranch(specialize=True), plan-specialised kernels of that schedule.",
        ("compile_s: construction of the multi-start solver (branch: br.compile, modules loaded); first_call_s: the first "
        "eager solve (native: Newton's kernels compile or load at first launch). compile_state 'cold' when the Warp kernel "
        "cache gained entries during construction + first call, else 'warm' (modules loaded from the cache)."),
    ]
    if not args.keep_loaded:
        notes.append("Every loaded Warp module is unloaded between rows, so 'warm' rows load from the kernel cache.")
    if not is_cuda:
        notes.append("CPU run: no CUDA graph; ms are eager calls (3 warm + timed) with synchronization.")
    result = {
        "benchmark": "ik",
        "machine": machine_info(device, packages=TORCH_PACKAGES),
        "robots": list(args.robots),
        "batches": list(args.batches),
        "configs": configs,
        "protocol": {
            "starts": STARTS, "iterations": ITERATIONS, "start_sampler": "nominal pose + 16 uniform within the joint limits (sampler='protocol')",
            "selection": "best start per problem by cost", "targets": f"FK of the nominal pose perturbed by U(-{args.spread}, {args.spread}) per scalar dof, clipped to limits",
            "seed": args.seed, "warm": args.warm, "timed": args.timed, "cuda_graph": is_cuda,
            "timing": "CUDA graph of the whole multi-start solve after one eager call; median of timed replays with sync"
            if is_cuda else "eager calls with synchronization (CPU: no CUDA graph)",
            "objectives": "position and rotation per end-effector, joint limits" + (", self and world collision (examples/g1_obstacle.py)"
                                                                                     if args.collision else ""),
            "native_jacobian": args.native_jacobian,
            "gate": "adapters.ik.matched_accuracy against native of the cell (cost within 0.2%, or every metric within 0.2% + 1 mm / 1e-3 rad / 1e-5)",
        },
        "specialize_supported": "specialize" in __import__("inspect").signature(br.compile).parameters,
        "pk": {"requested": bool(args.with_pk)},
        "robot_info": {},
        "notes": notes,
        "rows": [],
        "stopped": None,
    }
    if args.with_pk:
        ok, why = pk_available()
        result["pk"].update(available=ok, note=why, version_pinned=PK_VERSION,
                            timing="eager Python loop of torch kernels, torch.cuda.synchronize around each solve; no CUDA graph",
                            settings=dict(PK_SETTINGS, regularlization=args.pk_regularization,
                                          regularlization_note="pk's default 1e-9 is below float32 resolution (see PK_REGULARIZATION)"))
    out = Path(args.out)

    def out_of_time(what: str) -> bool:
        if args.time_limit is None or time.perf_counter() - start < args.time_limit:
            return False
        result["stopped"] = {"reason": f"--time-limit {args.time_limit:g} s reached", "elapsed_s": time.perf_counter() - start, "next": what}
        log(f"time limit reached before {what}: writing what exists")
        return True

    def add(row: dict):
        result["rows"].append(row)
        log(_fmt(row))
        summarize(result)
        write_json(out / "ik.json", result)

    stop = False
    for name in args.robots:
        entry = assets.entry(name)
        rel, floating, ee = entry.file, entry.floating, entry.end_effectors
        loaded = load_robot(name, device=device)
        model, robot = loaded.model, loaded.articulation
        bodies = [robot.body_index(n) for n in ee] if ee else list(default_end_effectors(robot))
        link_names = [robot.body_names[b].rsplit("/", 1)[-1] for b in bodies]
        pk_ok, pk_why = pk_applicable(floating, bodies)
        result["robot_info"][name] = {"file": rel, "floating": floating, "n_dofs": robot.n_dofs, "n_coords": model.joint_coord_count,
                                      "end_effectors": link_names, "pk_applicable": pk_ok, "pk_note": pk_why}
        log(f"{name}: {robot.n_dofs} dofs, {len(bodies)} end-effectors {link_names}, free root {floating}")
        for B in args.batches:
            q_nom, _, pos, rot = make_targets(model, robot, bodies, B, args.seed, args.spread)
            cell = {"model": model, "robot": robot, "B": B, "links": bodies, "link_names": link_names, "positions": pos, "rotations": rot,
                    "q_nominal": q_nom, "urdf": loaded.path, "is_cuda": is_cuda}
            if out_of_time(f"{name} B={B} native"):
                stop = True
                break
            want_pk = args.with_pk and result["pk"].get("available") and pk_ok
            ref = ref_m = ref_costs = starts = None  # --no-native (compile or cold-compile runs): branch rows alone, ungated
            try:
                if not args.no_native:
                    ref, ref_m, ref_costs, starts = warp_row(cell, "native", None, args, device, want_starts=want_pk)
            except Exception as exc:  # noqa: BLE001 - record and go on to the next cell
                row = {"robot": name, "solver": "native", "config": "native", "B": B, "error": f"{type(exc).__name__}: {exc}",
                       "gate": {"passed": False, "reason": "native failed: no reference for this cell"}}
                add(row)
                _cleanup(args)
                continue
            if ref is not None:
                ref.update(robot=name, metrics=summarize_metrics(ref_m, ref_costs), gate={"passed": True, "reason": "reference (native of the cell)"})
                add(ref)
                _cleanup(args)
            for config in configs:
                if out_of_time(f"{name} B={B} {config}"):
                    stop = True
                    break
                try:
                    row, m, costs, _ = warp_row(cell, "branch", config, args, device)
                    row.update(robot=name, metrics=summarize_metrics(m, costs),
                               gate=verify_ik.gate(m, ref_m, costs, ref_costs) if ref_m is not None else
                               {"passed": False, "reason": "not gated: --no-native (no reference)"})
                except Exception as exc:  # noqa: BLE001
                    row = {"robot": name, "solver": "branch", "config": config, "B": B, "error": f"{type(exc).__name__}: {exc}",
                           "gate": {"passed": False, "reason": "error"}}
                add(row)
                _cleanup(args)
            if stop:
                break
            if args.with_pk and ref is not None:
                if not result["pk"].get("available"):
                    pass  # noted once in result["pk"]
                elif not pk_ok:
                    pass  # noted per robot in robot_info
                elif out_of_time(f"{name} B={B} pk"):
                    stop = True
                    break
                else:
                    try:
                        row, m = pk_row(cell, args, starts, ITERATIONS)
                        row.update(robot=name, metrics=summarize_metrics(m), gate=verify_ik.gate(m, ref_m))
                    except Exception as exc:  # noqa: BLE001
                        row = {"robot": name, "solver": "pk", "config": "pk", "B": B, "error": f"{type(exc).__name__}: {exc}",
                               "gate": {"passed": False, "reason": "error"}}
                    add(row)
                    _cleanup(args)
        del model, robot, loaded
        gc.collect()
        if stop:
            break
    result["elapsed_s"] = time.perf_counter() - start
    return result


def _cleanup(args):
    import warp as wp

    gc.collect()
    wp.synchronize()
    if not args.keep_loaded:
        unload_modules()


# -- summaries, output, merge, plot ----------------------------------------------------------------


def summarize(result: dict) -> dict:
    """Per-cell winner (fastest gate-passing branch row), ratios branch-best/native and branch-best/pk,
    and cold/warm compile seconds per (robot, configuration)."""
    rows = result["rows"]
    winners, ratios = {}, {}
    cells = sorted({(r["robot"], r["B"]) for r in rows}, key=lambda c: (result["robots"].index(c[0]) if c[0] in result["robots"] else 99, c[1]))
    for robot, B in cells:
        here = [r for r in rows if r["robot"] == robot and r["B"] == B and not r.get("error")]
        key = f"{robot}/{B}"
        branch = [r for r in here if r["solver"] == "branch" and r["gate"]["passed"]]
        native = next((r for r in here if r["solver"] == "native"), None)
        pk = next((r for r in here if r["solver"] == "pk"), None)
        if branch:
            best = min(branch, key=lambda r: r["ms"])
            winners[key] = {"config": best["config"], "ms": best["ms"]}
        ratio = {"native_ms": native["ms"] if native else None, "pk_ms": pk["ms"] if pk else None,
                 "pk_gate": pk["gate"]["passed"] if pk else None, "branch_best_ms": winners[key]["ms"] if branch else None}
        ratio["branch_best_over_native"] = ratio["branch_best_ms"] / native["ms"] if branch and native else None
        ratio["branch_best_over_pk"] = ratio["branch_best_ms"] / pk["ms"] if branch and pk else None
        auto = next((r for r in here if r["config"] == AUTO), None)
        if auto is not None:  # what order/schedule "auto" ran, against every other gate-passing row of the cell
            others = [r for r in branch if r is not auto]
            fastest = min(others, key=lambda r: r["ms"]) if others else None
            ratio.update(auto_config=auto.get("configuration", {}).get("configuration"), auto_source=auto.get("configuration", {}).get("source"),
                         auto_ms=auto["ms"], auto_gate=auto["gate"]["passed"], auto_over_native=auto["ms"] / native["ms"] if native else None,
                         fastest_candidate=fastest["config"] if fastest else None, fastest_candidate_ms=fastest["ms"] if fastest else None,
                         auto_over_fastest_candidate=auto["ms"] / fastest["ms"] if fastest else None)
        ratios[key] = ratio
    compile_ = {}
    for r in rows:
        if r.get("error") or "compile_s" not in r or r["solver"] == "pk" or r.get("source") == "tuner":  # the tuner's: construction only
            continue
        c = compile_.setdefault(f"{r['robot']}/{r['config']}", {"cold_s": [], "warm_s": [], "cold_B": [], "warm_B": []})
        state = "cold" if r.get("compile_state") == "cold" else "warm"
        c[f"{state}_s"].append(r["compile_s"] + r["first_call_s"])
        c[f"{state}_B"].append(r["B"])
    for c in compile_.values():  # construction + first call; cold: the first (compiling) row, warm: median of the others
        c["cold_s"] = c["cold_s"][0] if c["cold_s"] else None
        c["warm_s"] = statistics.median(c["warm_s"]) if c["warm_s"] else None
        c["cold_B"] = c["cold_B"][0] if c["cold_B"] else None
    result["winners"], result["ratios"], result["compile"] = winners, ratios, compile_
    result["gate_failures"] = [f"{r['robot']}/{r['B']}/{r['config']}: {r['gate']['reason']}{_per_problem(r['gate'])}"
                               for r in rows if not r["gate"]["passed"]]
    return result


def write(result: dict, out: Path):
    summarize(result)
    write_json(out / "ik.json", result)
    plot(result, out / "ik.png")
    for key, r in result["ratios"].items():
        w = result["winners"].get(key, {})
        log(f"{key:16s} branch best {w.get('config', '-'):24s} {_num(r['branch_best_ms'])} ms  native {_num(r['native_ms'])} ms  "
            f"pk {_num(r['pk_ms'])} ms  best/native {_num(r['branch_best_over_native'])}  best/pk {_num(r['branch_best_over_pk'])}")
        if r.get("auto_ms") is not None:
            log(f"{key:16s} auto -> {r['auto_config']} ({r['auto_source']}) {_num(r['auto_ms'])} ms: {_num(r['auto_over_native'])} x native, "
                f"{_num(r['auto_over_fastest_candidate'])} x the fastest other gate-passing row ({r['fastest_candidate']})")
    log(f"{len(result['gate_failures'])} gate failures; wrote {out / 'ik.json'} and {out / 'ik.png'}")


def _num(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def tuner_rows(record: dict) -> list[dict]:
    """The candidates one ``newton-branch tune ROBOT --json`` record timed, as rows of this benchmark
    (``source: "tuner"``): each configuration's ms under the same protocol, its compile seconds and the
    tuner's gate against the tuner's own native reference (same structure, its scene's targets)."""
    rows = []
    for cell in record["cells"]:
        for c in cell["candidates"]:
            row = {"robot": record["robot"], "solver": "branch", "config": c["configuration"], "B": cell["batch"], "source": "tuner",
                   "tuner_native_ms": cell["native_ms"]}
            if "error" in c:
                row.update(error=c["error"], gate={"passed": False, "reason": "error"})
            else:
                row.update(ms=c["ms"], compile_s=c["compile_s"], gate={"passed": bool(c["gate_passed"]), "reason": c["gate"] or "passed"})
            rows.append(row)
    return rows


def tuning_summary(record: dict) -> dict:
    """Per robot: the tuner's wall time and, per batch, its winner and what it pruned or skipped."""
    return {"elapsed_s": record["elapsed_s"], "device_name": record.get("device_name"), "stopped": record.get("stopped"),
            "cells": {str(c["batch"]): {"winner": c["winner"], "winner_ms": c["winner_ms"], "native_ms": c["native_ms"],
                                        "seconds": c["seconds"], "timed": len(c["candidates"]),
                                        "pruned": [p["configuration"] for p in c["pruned"]], "skipped": c["skipped"]}
                      for c in record["cells"]}}


def _row_key(r: dict) -> tuple:
    return (r["robot"], r["B"], r["config"], r.get("source", "bench"))


def merge(paths, out: Path, tuner_records=()):
    """Join the JSON of several runs on one machine (robots or batches split over calls), and the
    candidate rows of ``newton-branch tune --json`` records (``tuner_rows``). A later part's row
    replaces an earlier one of the same (robot, B, config, source)."""
    parts = read_parts(paths)
    result = dict(parts[0])
    rows = latest_rows(parts, key=_row_key)
    tuning = dict(result.get("tuning") or {})
    for path in tuner_records:
        (record,) = read_parts([path])
        for r in tuner_rows(record):
            rows[_row_key(r)] = r
        tuning[record["robot"]] = tuning_summary(record)
    if tuning:
        result["tuning"] = tuning
    result["rows"] = list(rows.values())
    result["robots"] = list(dict.fromkeys(n for part in parts for n in part["robots"]))
    result["batches"] = sorted({b for part in parts for b in part["batches"]})
    result["configs"] = list(dict.fromkeys([c for part in parts for c in part["configs"]] + [r["config"] for r in result["rows"] if r["solver"] == "branch"]))
    result["robot_info"] = {k: v for part in parts for k, v in part["robot_info"].items()}
    result["notes"] = list(dict.fromkeys(n for part in parts for n in part["notes"]))
    result["runs"] = [{"machine": part["machine"], "robots": part["robots"], "batches": part["batches"], "stopped": part.get("stopped")}
                      for part in parts]
    result["stopped"] = [part["stopped"] for part in parts if part.get("stopped")] or None
    if len({(p["machine"].get("gpu"), p["machine"].get("device")) for p in parts}) > 1:
        result["notes"].append("WARNING: the merged parts ran on different devices; do not compare their timings")
    write(result, out)


def plot(result: dict, path: Path):
    plt = pyplot()
    robots = [r for r in result["robots"] if any(row["robot"] == r for row in result["rows"])] or result["robots"]
    n = max(len(robots), 1)
    cols = min(n, 4)
    rows_n = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows_n, cols, figsize=(3.6 * cols, 3.1 * rows_n), squeeze=False)
    cmap = plt.get_cmap("tab10")
    for ax in axes.flat[n:]:
        ax.axis("off")
    for ax, robot in zip(axes.flat, robots):
        rows = [r for r in result["rows"] if r["robot"] == robot and not r.get("error")]
        for k, config in enumerate(result["configs"]):
            pts = sorted((r["B"], r["ms"]) for r in rows if r["config"] == config)
            if pts:
                ax.plot(*zip(*pts), color=cmap(k % 10), alpha=0.25, lw=0.8, marker=".", ms=3)
        best = sorted((int(key.split("/")[1]), w["ms"]) for key, w in result["winners"].items() if key.split("/")[0] == robot)
        if best:
            ax.plot(*zip(*best), color="tab:red", lw=2, marker="o", ms=4, label="branch (best)")
        auto = sorted((r["B"], r["ms"]) for r in rows if r["config"] == AUTO)
        if auto:
            ax.plot(*zip(*auto), color="tab:green", lw=1.5, ls="--", marker="^", ms=4, label="branch auto (tuned)")
        for solver, color, label in (("native", "black", "native (Newton LM)"), ("pk", "tab:blue", "pytorch_kinematics")):
            pts = sorted((r["B"], r["ms"], r["gate"]["passed"]) for r in rows if r["solver"] == solver)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], color=color, lw=1.5, marker="s", ms=3, label=label)
                bad = [p for p in pts if not p[2]]
                if bad:
                    ax.plot([p[0] for p in bad], [p[1] for p in bad], "x", color="tab:orange", ms=8, mew=2,
                            label="gate failed" if solver == "pk" else None)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        info = result.get("robot_info", {}).get(robot, {})
        ax.set_title(f"{robot} ({info.get('n_dofs', '?')} dof)", fontsize=9)
        ax.set_xlabel("batch size B", fontsize=8)
        ax.set_ylabel("ms per multi-start solve", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, which="both", alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    m = result["machine"]
    timing = "CUDA graph replays" if result["protocol"].get("cuda_graph") else "eager calls (no CUDA graph)"
    fig.suptitle(f"single-frame IK, {STARTS} starts x {ITERATIONS} LM iterations, best by cost; faint: each branch configuration; "
                 f"{timing}\n{m.get('gpu') or m['device']}, {m['date'][:10]}", fontsize=8)
    save_figure(fig, path, dpi=130)


NATIVE_TWIN = "native_twin"  # the solver of a twin row (not a branch candidate, not the reference)
TWIN_PREFIX = "native:"  # --configs native:autodiff / native:mixed / native:analytic


def twin_jacobian(config: str | None) -> str | None:
    """The Jacobian mode of a native twin row (``native:MODE``), else ``None``."""
    return config[len(TWIN_PREFIX):] if config and config.startswith(TWIN_PREFIX) else None


def config_name(name: str, allow_auto: bool = True) -> str:
    """``name`` if it spells a configuration (``configs.parse``), a native twin (``native:autodiff``,
    ``native:mixed``, ``native:analytic``: Newton's solver in that Jacobian mode, gated against the
    reference like a branch row, which measures how far two float-different runs of the same algorithm
    part) or, with ``allow_auto``, is ``"auto"``: the ``--configs`` type of this script and of
    ``bench/prebuild.py``."""
    if name == AUTO and allow_auto:
        return name
    if twin_jacobian(name) is not None:
        if twin_jacobian(name) not in ("autodiff", "mixed", "analytic"):
            raise argparse.ArgumentTypeError(f"{name!r}: a native twin is native:autodiff, native:mixed or native:analytic")
        return name
    try:
        configs.parse(name)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return name


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    parser.add_argument("--batches", nargs="+", type=int, default=list(BATCHES))
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), type=config_name,
                        help="branch configurations (plan/schedule[+specialize][@block_dim], e.g. tree/fused+specialize@128) or 'auto'")
    parser.add_argument("--tuning-cache", default=None, metavar="FILE", help="the tuning cache the 'auto' rows read (default: the user's)")
    parser.add_argument("--with-pk", action="store_true", help="add pytorch_kinematics rows where it imports and applies")
    parser.add_argument("--pk-regularization", type=float, default=PK_REGULARIZATION, help="pytorch_kinematics' regularlization of J J^T")
    parser.add_argument("--device", default=None)
    parser.add_argument("--collision", action="store_true",
                        help="add examples/g1_obstacle.py's self- and world-collision objectives to every solver (G1 robots)")
    parser.add_argument("--native-jacobian", default="analytic", choices=("analytic", "autodiff", "mixed"),
                        help="native IKOptimizerLM's jacobian_mode (branch rows are exact in every mode)")
    parser.add_argument("--warm", type=int, default=3)
    parser.add_argument("--timed", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0, help="targets and the start sampler")
    parser.add_argument("--spread", type=float, default=0.5, help="perturbation of the nominal pose per dof [rad or m]")
    parser.add_argument("--time-limit", type=float, default=None, metavar="S", help="stop adding rows after S seconds and write what exists")
    parser.add_argument("--profile", action="store_true", help="CUDA: add each row's GPU time per kernel (one eager solve)")
    parser.add_argument("--keep-loaded", action="store_true", help="do not unload Warp modules between rows")
    parser.add_argument("--no-native", action="store_true",
                        help="no native reference rows (the branch rows go ungated): to compile or time cold compiles in parallel processes")
    parser.add_argument("--out", default=str(RESULTS / "ik"))
    parser.add_argument("--merge", nargs="+", default=None, metavar="JSON", help="join earlier runs' JSON into --out and plot")
    parser.add_argument("--tuner-records", nargs="+", default=(), metavar="JSON",
                        help="with --merge: add the candidates each 'newton-branch tune ROBOT --json' record timed as rows (source 'tuner')")
    args = parser.parse_args(argv)
    if args.tuner_records and not args.merge:
        parser.error("--tuner-records goes with --merge (the benchmark run(s) whose auto rows the tuner's candidates are compared with)")
    if args.merge:
        merge(args.merge, Path(args.out), args.tuner_records)
        return 0
    result = run(args)
    write(result, Path(args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
