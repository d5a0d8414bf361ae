"""The runner behind ``newton-branch ik``, ``run`` and ``regress``: a :class:`~.scene_files.Scene` prepared
(robot loaded, targets built and checked against the model), solved with a registry solver under the benchmark
protocol, and its summary and files.

Every check that needs no model ran on parsing (``scene_files``); :func:`prepare` runs the rest right after
the robot is loaded, before any solver kernel exists.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from newton_branch.adapters.ik import SUCCESS_POSITION, SUCCESS_ROTATION
from newton_branch.apps.robots import LoadedRobot, load_robot

from . import timing
from .compiling import settle
from .progress import plural, step
from .scene_common import SceneError, robot_name
from .scene_files import Scene, check_npz, check_solver

DEFAULT_JACOBIAN_MODE = "analytic"  # the runner's jacobian_mode unless solver_options set one (the benchmark's native reference)


# -- preparing: the robot, the targets and every check that needs the model ------------------------


@dataclass
class Prepared:
    """A scene with its robot loaded and its targets built, checked and ready to solve.

    Attributes:
        scene: The scene.
        loaded: The robot (``newton.Model`` on the run's device, ``br.Articulation``).
        links: End-effector link names, ``E`` of them.
        positions: Target positions ``(n, E, 3)`` [m]; rotations: ``(n, E, 4)`` or ``None``.
        joint_q: Nominal pose per problem ``(n, joint_coord_count)`` (seed 0 of every problem).
        posture_weights, rest_pose: Posture objective (``(joint_dof_count,)``, ``(joint_coord_count,)``) or ``None``.
        rng_seed: Seed of the start sampler.
    """

    scene: Scene
    loaded: LoadedRobot
    links: list[str]
    positions: np.ndarray
    rotations: np.ndarray | None
    joint_q: np.ndarray
    posture_weights: np.ndarray | None
    rest_pose: np.ndarray | None
    rng_seed: int

    @property
    def n(self) -> int:
        return self.positions.shape[0]


def read_targets(scene: Scene) -> tuple[np.ndarray, np.ndarray | None, tuple[str, ...] | None]:
    """``positions (n, E, 3)``, ``rotations (n, E, 4)`` or ``None``, ``links`` or ``None`` of a targets
    file, checked (shapes, finite values, unit quaternions, ``batch <= n``) and cut to ``batch`` rows.

    Raises:
        SceneError: Naming the file and the array.
    """
    where = f"{scene._where}: targets file {scene.targets}"
    check_npz(scene.targets, where)
    try:
        data = np.load(scene.targets, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise SceneError(f"{where} could not be read: {exc}") from None
    unknown = sorted(set(data.files) - {"positions", "rotations", "links"})
    if unknown or "positions" not in data.files:
        raise SceneError(f"{where}: holds {', '.join(data.files) or 'nothing'}; expected 'positions' (n, E, 3), optional "
                         f"'rotations' (n, E, 4) and 'links' (E,)")
    pos = np.asarray(data["positions"], np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] == 0:
        raise SceneError(f"{where}: positions must have shape (n, E, 3) with n >= 1, got {pos.shape}")
    n, E = pos.shape[:2]
    rot = None
    if "rotations" in data.files:
        rot = np.asarray(data["rotations"], np.float64)
        if rot.shape != (n, E, 4):
            raise SceneError(f"{where}: rotations must have shape ({n}, {E}, 4) like positions, got {rot.shape}")
    for what, arr in (("positions", pos), ("rotations", rot)):
        if arr is not None and not np.all(np.isfinite(arr)):
            bad = np.flatnonzero(~np.isfinite(arr).reshape(n, -1).all(axis=1))
            raise SceneError(f"{where}: {what} of problems {bad[:8].tolist()} are not finite (NaN or inf)")
    if rot is not None and np.any(np.abs(np.linalg.norm(rot, axis=-1) - 1.0) > 1e-3):
        raise SceneError(f"{where}: rotations must be unit quaternions (x, y, z, w)")
    links = None
    if "links" in data.files:
        links = tuple(str(s) for s in np.asarray(data["links"]).reshape(-1))
        if len(links) != E:
            raise SceneError(f"{where}: links names {len(links)} end-effectors; positions have {E}")
    batch = scene.batch or n
    if batch > n:
        raise SceneError(f"{where}: batch {batch} is more than the {n} problems it holds")
    return pos[:batch].astype(np.float32), None if rot is None else rot[:batch].astype(np.float32), links


def perturbed_pose(loaded: LoadedRobot, rng: np.random.Generator, n: int, scale: float, locked: Sequence[int] = (),
                   nominal: np.ndarray | None = None) -> np.ndarray:
    """``(n, joint_coord_count)``: the nominal pose (``model.joint_q`` unless ``nominal`` is given) with
    every coordinate of a one-coordinate joint (revolute, prismatic, D6 axis) moved uniformly within
    ``+-scale`` and clipped to its limits; free and ball joints and the joints of bodies ``locked`` stay
    nominal."""
    from newton_branch.adapters.ik import SCALAR_JOINTS, dof_coordinates

    model, full = loaded.model, loaded.articulation
    q = np.tile(np.asarray(model.joint_q.numpy() if nominal is None else nominal, np.float64), (n, 1))
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    coord = dof_coordinates(model)
    for b in range(full.n_bodies):
        if b in locked or full.joint_types[b] not in SCALAR_JOINTS:
            continue
        for d in range(full.dof_start[b], full.dof_start[b] + full.dof_width[b]):
            c = coord[d]
            q[:, c] = np.clip(q[:, c] + rng.uniform(-scale, scale, n), lo[d], hi[d])
    return q.astype(np.float32)


def prepare(scene: Scene, device: str | None = None, log: Callable[[str], None] | None = None) -> Prepared:
    """Load the robot on ``device`` and build the scene's targets, checking every name and value
    against the model before any solver exists.

    Raises:
        SceneError: Naming the item: an end-effector link or locked joint the robot lacks, a targets
            file whose links or size do not fit, a posture rest pose of the wrong length.
    """
    from newton_branch.adapters.ik import forward_kinematics, link_bodies, resolve_locked_joints

    from .problems import default_end_effectors

    where = scene._where
    if scene.frames is not None:
        raise SceneError(f"{where}: a trajectory scene (frames = {scene.frames}); prepare it with newton_branch.apps.trajectories "
                         f"(trajectories.prepare(trajectories.from_scene(scene)))")
    file_targets = read_targets(scene) if scene.targets != "perturbed" else None  # before loading anything
    loaded = load_robot(scene.robot, floating=scene.floating, device=device or default_device())
    model, full = loaded.model, loaded.articulation
    if log:
        root = f"free root {', '.join(full.short_name(b) for b in full.free_roots)}" if full.free_roots else "fixed root"
        log(f"robot {robot_name(loaded.path)}: {full.n_bodies} bodies, {full.n_dofs} dofs, {root}")
    links = list(scene.end_effectors) if scene.end_effectors else None
    if file_targets is not None and file_targets[2] is not None:
        if links is not None and tuple(links) != file_targets[2]:
            raise SceneError(f"{where}: end_effectors {links} differ from the targets file's links {list(file_targets[2])}")
        links = list(file_targets[2])
    if links is None:
        links = [full.short_name(b) for b in default_end_effectors(full)]
    try:
        bodies = link_bodies(full, links, "end-effector link")
    except ValueError as exc:
        raise SceneError(f"{where}: {exc}") from None
    try:
        locked = resolve_locked_joints(model, list(scene.locked_joints))
    except (ValueError, TypeError) as exc:
        raise SceneError(f"{where}: {exc}") from None
    rest = weights = None
    if scene.posture_weight is not None:
        from newton_branch.adapters.ik import SCALAR_JOINTS

        weights = np.zeros(model.joint_dof_count, np.float32)
        for b in range(full.n_bodies):
            if full.joint_types[b] in SCALAR_JOINTS and b not in locked:
                weights[full.dof_start[b] : full.dof_start[b] + full.dof_width[b]] = scene.posture_weight
        rest = model.joint_q.numpy().astype(np.float32) if scene.posture_rest == "nominal" else np.asarray(scene.posture_rest, np.float32)
        if rest.shape != (model.joint_coord_count,):
            raise SceneError(f"{where}: posture.rest has {rest.size} entries; the robot has {model.joint_coord_count} joint coordinates")
    rng = np.random.default_rng(scene.seed)
    if file_targets is not None:
        positions, rotations, _ = file_targets
        if positions.shape[1] != len(links):
            raise SceneError(f"{where}: targets file {scene.targets} has {positions.shape[1]} end-effectors per problem; "
                             f"the scene names {len(links)} ({', '.join(links)})")
    else:
        n = scene.batch or 16
        q_t = perturbed_pose(loaded, rng, n, scene.scale, locked)
        pose = forward_kinematics(model, q_t)[:, bodies]
        positions = pose[..., :3].copy()
        rotations = pose[..., 3:].copy() if scene.rotations else None
    n = positions.shape[0]
    joint_q = np.tile(model.joint_q.numpy().astype(np.float32), (n, 1))
    return Prepared(scene, loaded, links, positions, rotations, joint_q, weights, rest, int(rng.integers(1 << 30)))


def default_device() -> str:
    """``"cuda:0"`` where CUDA is present, else ``"cpu"``."""
    import warp as wp

    return "cuda:0" if wp.is_cuda_available() else "cpu"


# -- solving and measuring --------------------------------------------------------------------------


@dataclass
class RunResult:
    """One solve of a prepared scene.

    Attributes:
        prepared: What was solved.
        solver: Its name; solver_obj: the solver object (a ``newton.ik.IKSolver``: ``IKSolverBranch`` or
            ``IKSolverNative`` for the built-ins).
        joint_q: Best configuration per problem ``(n, joint_coord_count)``; costs: its cost ``(n,)``.
        metrics: ``adapters.ik.ik_metrics`` of ``joint_q``.
        times: Seconds per timed solve; timing: how they were taken.
        construct_seconds, first_solve_seconds: Solver construction and its first (cold) solve.
        modules_compiled: Warp modules compiled (added to the kernel cache) during construction and the first solve.
        first_solution_time: ``time.time()`` when the first solve returned (its solution: ``joint_q``).
    """

    prepared: Prepared
    solver: str
    solver_obj: object
    joint_q: np.ndarray
    costs: np.ndarray
    metrics: dict
    times: list
    timing: str
    construct_seconds: float
    first_solve_seconds: float
    warm_solve_seconds: float
    modules_compiled: int
    first_solution_time: float | None = None

    @property
    def time_per_solve(self) -> float:
        return statistics.median(self.times)

    @property
    def compile_seconds(self) -> float:
        """Construction plus the first solve, less a warm solve: kernel compilation or cache loading."""
        return max(self.construct_seconds + self.first_solve_seconds - self.warm_solve_seconds, 0.0)

    def summary(self) -> dict:
        """The documented JSON record (see ``newton-branch ik --help``)."""
        return summary(self)


def solve(prep: Prepared, solver: str | None = None, options: dict | None = None, *, repeats: int = 3,
          log: Callable[[str], None] | None = None) -> RunResult:
    """Build the scene's solver (or ``solver`` with ``options``), solve once cold, then time it.

    The scene translates to ``IKSolver``'s vocabulary, the one call of every ``"ik"`` solver of the
    registry: ``factory(model, n, objectives, n_seeds=starts, sampler="protocol", rng_seed=...,
    jacobian_mode=..., joint_dof_mask=<locked joints held>, **options)`` with the objectives built here
    (targets, joint limits, and ``IKObjectivePosture`` for ``[posture]``), then ``step(q_in, q_out,
    iterations=iterations)``; the costs are ``adapters.ik.best_costs`` of the solver.

    Timing follows the benchmark protocol of docs/design.md on CUDA: the solve (``step``: sample, 24 LM iterations, select)
    captured in a CUDA graph after eager calls, replayed 3 times warm, then the median of 20 synchronized
    replays. On the CPU: the median wall time of ``repeats`` synchronized eager solves after the warm-up.
    The reported configuration is the first solve's. ``log`` receives one line per phase.
    """
    import warp as wp

    from newton_branch import registry
    from newton_branch.adapters.ik import PROTOCOL, best_costs, ik_metrics, locked_dof_mask, make_objectives

    scene = prep.scene
    name = solver or scene.solver
    if options is None:
        options = scene.solver_options if name == scene.solver else {}
    check_solver(name, options, scene._where)
    model = prep.loaded.model
    device = model.device
    objectives = make_objectives(model, prep.links, prep.positions, prep.rotations, posture_weights=prep.posture_weights,
                                 rest_pose=prep.rest_pose)
    kwargs = {"n_seeds": scene.starts, "sampler": PROTOCOL, "rng_seed": prep.rng_seed, "jacobian_mode": DEFAULT_JACOBIAN_MODE}
    if scene.locked_joints:
        kwargs["joint_dof_mask"] = wp.array(locked_dof_mask(model, list(scene.locked_joints)), dtype=wp.bool, device=device)
    kwargs.update(options)
    iterations = scene.iterations
    factory = registry.get("ik", name)

    what = (f"compiling the {name} solver and solving once ({scene.starts} starts x {plural(prep.n, 'problem')}, "
            f"{iterations} LM iterations)")
    with step(log, what, compiles=True) as built:
        t0 = time.perf_counter()
        ms = factory(model, prep.n, objectives, **kwargs)
        t1 = time.perf_counter()
        q_in = wp.array(prep.joint_q, dtype=wp.float32, device=device)
        q_out = wp.zeros_like(q_in)
        ms.step(q_in, q_out, iterations=iterations)
        wp.synchronize_device(device)
        t2 = time.perf_counter()
    first_solution_time = time.time()
    joint_q, costs = q_out.numpy().copy(), best_costs(ms)
    settle(ms, log)  # a background compile lands first: the timed solves run the configuration chosen
    how = "CUDA graph capture, 3 warm + 20 timed replays" if device.is_cuda else f"{plural(max(repeats, 1), 'eager solve')}"
    with step(log, f"timing: {how}"):
        t3 = time.perf_counter()
        ms.step(q_in, q_out, iterations=iterations)
        wp.synchronize_device(device)
        warm = time.perf_counter() - t3
        if device.is_cuda:
            measured = timing.measure(lambda: ms.step(q_in, q_out, iterations=iterations), device)
            times, how = [m / 1e3 for m in measured.ms], measured.describe()
        else:  # the warm-up solve counts: CPU solves take seconds
            measured = timing.measure(lambda: ms.step(q_in, q_out, iterations=iterations), device, warm=0, timed=max(repeats, 1) - 1)
            times = [warm] + [m / 1e3 for m in measured.ms]
            how = f"CPU wall time, median of {plural(len(times), 'eager solve')} after warm-up"
    metrics = ik_metrics(model, joint_q, prep.links, prep.positions, prep.rotations)
    return RunResult(prep, name, ms, joint_q, costs, metrics, times, how, t1 - t0, t2 - t1, warm, built.compiled, first_solution_time)


def _stats(values) -> dict:
    v = np.asarray(values, np.float64).reshape(-1)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def versions() -> dict:
    """Versions of the stack: newton-branch, newton, warp, numpy, python."""
    import importlib.metadata
    import platform

    out = {}
    for dist in ("newton-branch", "newton", "warp-lang", "numpy"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = None
    out["python"] = platform.python_version()
    return out


def summary(result: RunResult) -> dict:
    """JSON-ready record of a run. Errors in [m] and [rad]; times in [s]."""
    import datetime

    import warp as wp

    prep, m, ms = result.prepared, result.metrics, result.solver_obj
    scene, full = prep.scene, prep.loaded.articulation
    device = prep.loaded.model.device
    solver_report = getattr(ms, "solver", None)
    report = solver_report.report() if hasattr(solver_report, "report") else None
    rot = m.get("rotation_error")
    out = {
        "scene": scene.name,
        "scene_file": scene.source,
        "robot": prep.loaded.path,
        "robot_name": robot_name(prep.loaded.path),
        "floating": scene.floating,
        "dofs": full.n_dofs,
        "end_effectors": prep.links,
        "locked_joints": list(scene.locked_joints),
        "targets": scene.targets,
        "seed": scene.seed,
        "scale": scene.scale if scene.targets == "perturbed" else None,
        "batch": prep.n,
        "starts": scene.starts,
        "iterations": scene.iterations,
        "solver": result.solver,
        "plan": getattr(ms, "order", None),
        "schedule": getattr(ms, "schedule_kind", None),
        "specialize": getattr(ms, "specialize", None),
        "configuration": getattr(ms, "configuration", None),
        "device": str(device),
        "device_name": wp.get_device(device).name,
        "position_error_median": _stats(m["position_error"])["median"],
        "position_error_p95": _stats(m["position_error"])["p95"],
        "position_error_max": _stats(m["position_error"])["max"],
        "rotation_error_median": None if rot is None else _stats(rot)["median"],
        "rotation_error_p95": None if rot is None else _stats(rot)["p95"],
        "rotation_error_max": None if rot is None else _stats(rot)["max"],
        "position_rms": m["position_rms"],
        "rotation_rms": m.get("rotation_rms"),
        "limit_violation_max": m["limit_max"],
        "success_rate": m["success_rate"],
        "success_thresholds": {"position_m": SUCCESS_POSITION, "rotation_rad": SUCCESS_ROTATION},
        "cost_total": float(result.costs.sum()),
        "time_per_solve_s": result.time_per_solve,
        "solve_times_s": list(result.times),
        "timing": result.timing,
        "compile_seconds": result.compile_seconds,
        "first_solve_seconds": result.first_solve_seconds,
        "modules_compiled": result.modules_compiled,
        "kernel_cache": "warm" if result.modules_compiled == 0 else "cold",
        "branch_compile": None if report is None else {k: report[k] for k in ("modules_compiled", "modules_cached", "load_seconds",
                                                                              "compile_seconds")},
        "plan_report": None if report is None else {k: report["plan"].get(k) for k in ("fronts", "depth", "max_separator", "nnz_L")},
        "versions": versions(),
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
    return out


def write(result: RunResult, npz_path: str | os.PathLike) -> tuple[Path, Path]:
    """Write the configurations (``.npz``: ``joint_q`` ``(n, coords)``, ``costs``, ``positions``,
    ``rotations`` if any, ``links``, ``position_error`` ``(n, E)``, ``rotation_error``, ``success``)
    and the summary as JSON beside it (same stem). Returns both paths."""
    import json

    npz_path = Path(npz_path)
    if npz_path.suffix != ".npz":
        npz_path = npz_path.with_suffix(npz_path.suffix + ".npz")
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    m, prep = result.metrics, result.prepared
    arrays = {"joint_q": result.joint_q, "costs": result.costs, "positions": prep.positions, "links": np.asarray(prep.links),
              "position_error": m["position_error"], "success": m["success"]}
    if prep.rotations is not None:
        arrays.update(rotations=prep.rotations, rotation_error=m["rotation_error"])
    np.savez(npz_path, **arrays)
    json_path = npz_path.with_suffix(".json")
    json_path.write_text(json.dumps(summary(result), indent=2) + "\n")
    return npz_path, json_path
