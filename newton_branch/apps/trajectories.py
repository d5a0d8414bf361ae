"""The waypoint-tracking trajectory task (paper Sec. IV-b) behind ``newton-branch traj``: targets, the
solve under the benchmark protocol, its summary, its files and its plot.

The task: ``problems`` trajectories of ``frames`` frames at ``1 / dt`` Hz (30 Hz). Each problem draws
``waypoints`` joint configurations (default one per 18 frames, 2 to 6: ``default_waypoints``), the first the
nominal pose (the robot file's, clipped to the joint limits), the others that pose perturbed uniformly by
``+-scale`` per one-coordinate joint (clipped to the limits), interpolated linearly to one per frame; the
targets are their forward kinematics (position and, with ``rotations``, orientation of every end-effector),
so every frame's target is reachable. The solve starts from the nominal pose repeated, frame 0 fixed (the
first waypoint), and runs ``iterations`` LM iterations under Newton's per-frame objectives (position 1,
rotation 0.5, joint limits 10), velocity smoothness (0.05), acceleration smoothness (0.0005; 0 on the paper's
velocity-only robots, the G1 with hands and the H1) and a joint reference to the nominal pose (1e-3); off
unless weighted: jerk, the velocity-limit hinge, frame anchors (each pulled to its waypoint-path
configuration) and gravity torques (``trajectory_terms``, docs/trajectory.md).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from newton_branch.apps.robots import LoadedRobot, RobotSource, load_robot
from newton_branch.verify.trajectory import COST_GATE, describe, gate_verdict  # noqa: F401 - COST_GATE: part of this module's names

from . import timing
from .compiling import settle
from .progress import plural, step
from .trajectory_terms import DEFAULT_WEIGHTS, check_terms  # noqa: F401 - DEFAULT_WEIGHTS: part of this module's names

VELOCITY_ONLY = ("g1_hands", "g1_hands_mjcf", "h1")  # the paper: smoothness on joint velocities only
TIMED = 10  # the trajectory protocol: 3 warm and 10 timed replays


WAYPOINT_SPACING = 18  # frames between waypoints by default (0.6 s at 30 Hz, as Newton's upstream trajectory example)
MAX_DEFAULT_WAYPOINTS = 6


def parse_limits(text: str | None, option: str) -> tuple[float, ...] | None:
    """``"2.5"`` or ``"2.6,2.6,5.3"`` as floats (``None`` for ``None``).

    Raises:
        ValueError: Naming ``option`` for a value that is not a comma-separated list of numbers.
    """
    if text is None:
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"{option} {text!r}: give one velocity or comma-separated velocities [rad/s or m/s], e.g. 2.5 or 2.6,2.6,5.3") from None


def default_waypoints(frames: int) -> int:
    """One waypoint per ``WAYPOINT_SPACING`` frames after the first, 2 to ``MAX_DEFAULT_WAYPOINTS``."""
    return min(MAX_DEFAULT_WAYPOINTS, max(2, 1 + (frames - 1) // WAYPOINT_SPACING))


@dataclass(frozen=True)
class TrajectoryTask:
    """One trajectory task: robot, horizon, problems, targets and solver.

    ``anchors``: frames (1 .. frames - 1; frame 0 is fixed) pulled to the waypoint path; ``velocity_limits``:
    the hinge's limits [rad/s or m/s], one number or one per dof (``None``: the robot file's).

    Raises:
        ValueError: On construction, naming the field: fewer than 2 frames, no problem, fewer than 2
            waypoints or more than frames, a non-positive ``dt``, ``scale``, iteration count or velocity
            limit, an anchor frame out of range, fixed or repeated, or a negative or non-finite weight.
    """

    robot: RobotSource
    frames: int
    problems: int = 1
    floating: bool | None = None
    end_effectors: tuple[str, ...] | None = None
    waypoints: int | None = None
    seed: int = 0
    scale: float = 0.5
    rotations: bool = True
    dt: float = 1.0 / 30.0
    iterations: int = 32
    solver: str = "branch"
    options: dict = field(default_factory=dict)
    weights: dict = field(default_factory=dict)
    anchors: tuple[int, ...] = ()
    velocity_limits: float | tuple[float, ...] | None = None

    def __post_init__(self):
        if self.frames < 2:
            raise ValueError(f"--frames must be at least 2 (a trajectory has two frames or more), got {self.frames}")
        if self.problems < 1:
            raise ValueError(f"--problems must be at least 1, got {self.problems}")
        if self.waypoints is None:
            object.__setattr__(self, "waypoints", default_waypoints(self.frames))
        if not 2 <= self.waypoints <= self.frames:
            raise ValueError(f"--waypoints must be in 2 .. frames ({self.frames}), got {self.waypoints}")
        if self.iterations < 1:
            raise ValueError(f"--iterations must be at least 1, got {self.iterations}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive time step in seconds, got {self.dt}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"--scale must be positive, got {self.scale}")
        object.__setattr__(self, "anchors", tuple(self.anchors))
        check_terms(self.frames, self.weights, self.anchors, self.velocity_limits)

    def weight(self, name: str) -> float:
        if name in self.weights:
            return float(self.weights[name])
        if name == "acceleration" and self.robot.name in VELOCITY_ONLY:
            return 0.0
        return DEFAULT_WEIGHTS[name]


@dataclass
class Prepared:
    """A task's robot and targets, ready to solve (rows ``p * frames + t``).

    Attributes:
        task, loaded, links: The task, its robot and its end-effector links.
        bodies: The links' body indices.
        target_q: ``(P*T, C)`` interpolated waypoint configurations (the targets' source).
        positions, rotations: ``(P*T, E, 3)`` and ``(P*T, E, 4)`` (``None`` without rotations).
        start: ``(P*T, C)`` the nominal pose (clipped to the limits) repeated; frame 0 is the first waypoint,
            that pose.
    """

    task: TrajectoryTask
    loaded: LoadedRobot
    links: list[str]
    bodies: list[int]
    target_q: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray | None
    start: np.ndarray

    def with_solver(self, solver: str, options: dict | None = None) -> Prepared:
        """The same robot and targets for another registry solver (and its options)."""
        return dataclasses.replace(self, task=dataclasses.replace(self.task, solver=solver, options=dict(options or {})))


def within_limits(model, q) -> np.ndarray:
    """``q`` (``[joint_coord_count]``) with every one-coordinate joint's coordinate clipped to its limits
    (a robot file's zero pose may lie outside them, e.g. the FR3's joints 4 and 6)."""
    from newton_branch.adapters.trajectory import scalar_dof_coordinates

    q = np.array(q, np.float32)
    coords = scalar_dof_coordinates(model)
    dofs = np.flatnonzero(coords >= 0)
    q[coords[dofs]] = np.clip(q[coords[dofs]], model.joint_limit_lower.numpy()[dofs], model.joint_limit_upper.numpy()[dofs])
    return q


def prepare(task: TrajectoryTask, device: str | None = None, log: Callable[[str], None] | None = None) -> Prepared:
    """Load the robot and build the targets.

    Raises:
        ValueError: For an end-effector link the robot lacks (naming it).
    """
    from newton_branch.adapters.ik import forward_kinematics, link_bodies

    from .problems import default_end_effectors
    from .scenes import default_device, perturbed_pose

    floating = task.robot.floating if task.floating is None else task.floating
    loaded = load_robot(task.robot.path, floating=floating, device=device or default_device())
    model, full = loaded.model, loaded.articulation
    links = list(task.end_effectors or task.robot.end_effectors or [full.short_name(b) for b in default_end_effectors(full)])
    bodies = link_bodies(full, links, "end-effector link")
    if task.velocity_limits is not None:
        from newton_branch.adapters.trajectory import velocity_limits

        velocity_limits(model, task.velocity_limits)  # its size, before any kernel
    if log:
        log(f"robot {task.robot.name} ({loaded.path}): {full.n_dofs} dofs; end-effectors {', '.join(links)}; "
            f"{plural(task.problems, 'trajectory', 'trajectories')} x {task.frames} frames")
    rng = np.random.default_rng(task.seed)
    P, T, W = task.problems, task.frames, task.waypoints
    nominal = within_limits(model, model.joint_q.numpy())
    way = perturbed_pose(loaded, rng, P * W, task.scale, nominal=nominal).reshape(P, W, -1)  # clipped to the limits
    way[:, 0] = nominal
    at = waypoint_frames(T, W)
    t = np.arange(T)
    k = np.minimum(np.searchsorted(at, t, side="right") - 1, W - 2)
    f = ((t - at[k]) / (at[k + 1] - at[k]))[None, :, None]
    target_q = ((1.0 - f) * way[:, k] + f * way[:, k + 1]).reshape(P * T, -1).astype(np.float32)
    with step(log, "targets: forward kinematics of the waypoint path", compiles=True):
        pose = forward_kinematics(model, target_q)[:, bodies]
    start = np.tile(nominal, (P * T, 1))
    return Prepared(task, loaded, links, bodies, target_q, pose[..., :3].astype(np.float32),
                    pose[..., 3:].astype(np.float32) if task.rotations else None, start)


def waypoint_frames(frames: int, waypoints: int) -> np.ndarray:
    """The (fractional) frames of the waypoints, evenly spread from frame 0 to the last frame."""
    return np.linspace(0.0, frames - 1, waypoints)


def objectives(prep: Prepared) -> list:
    """Newton's per-frame objectives and the trajectory terms of the task (see the module docstring)."""
    import newton.ik as nik
    import warp as wp

    from newton_branch.adapters import trajectory as tj

    task, model = prep.task, prep.loaded.model
    dev = model.device
    objs = []
    for e, body in enumerate(prep.bodies):
        objs.append(nik.IKObjectivePosition(body, wp.vec3(0.0, 0.0, 0.0), wp.array(prep.positions[:, e], dtype=wp.vec3, device=dev),
                                            weight=task.weight("position")))
        if prep.rotations is not None:
            objs.append(nik.IKObjectiveRotation(body, wp.quat_identity(), wp.array(prep.rotations[:, e], dtype=wp.vec4, device=dev),
                                                weight=task.weight("rotation")))
    objs.append(nik.IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper, weight=task.weight("limit")))
    for d, name in ((1, "velocity"), (2, "acceleration"), (3, "jerk")):
        if task.weight(name) > 0:
            objs.append(tj.IKObjectiveSmoothness(model, derivative=d, dt=task.dt, weight=task.weight(name)))
    if task.weight("reference") > 0:
        objs.append(tj.IKObjectiveJointReference(model, within_limits(model, model.joint_q.numpy()), weight=task.weight("reference")))
    if task.weight("velocity_limit") > 0:
        objs.append(tj.IKObjectiveVelocityLimit(model, task.velocity_limits, dt=task.dt, weight=task.weight("velocity_limit")))
    if task.anchors and task.weight("anchor") > 0:
        path = prep.target_q.reshape(task.problems, task.frames, -1)
        objs.append(tj.IKObjectiveFrameAnchor(model, task.anchors, path[:, list(task.anchors)], weight=task.weight("anchor")))
    if task.weight("gravity_torque") > 0:
        objs.append(tj.IKObjectiveGravityTorque(model, weight=task.weight("gravity_torque")))
    return objs


@dataclass
class TrajectoryResult:
    """A solved task: final coordinates ``joint_q (P*T, C)``, per-trajectory costs, timing and the solver."""

    prep: Prepared
    joint_q: np.ndarray
    costs: np.ndarray
    timing: timing.Timing
    construct_seconds: float
    first_call_seconds: float
    solver: object
    device: str
    modules_compiled: int = 0


def build(prep: Prepared):
    """``(solver, q_in, out)``: the registry's trajectory solver of ``prep`` (frame 0 fixed), the start
    configurations ``q_in`` and a zeroed output of its shape (``(problems * frames, coords)``, float32)."""
    import warp as wp

    from newton_branch import registry

    task, model = prep.task, prep.loaded.model
    factory = registry.get("trajectory", task.solver)
    solver = factory(model, task.frames, objectives(prep), task.problems, fixed_frames=(0,), **task.options)
    q_in = wp.array(prep.start, dtype=wp.float32, device=model.device)
    return solver, q_in, wp.zeros_like(q_in)


def solve(prep: Prepared, log: Callable[[str], None] | None = None) -> TrajectoryResult:
    """Build the registry's trajectory solver, run one eager solve (compiles), then time the whole
    ``iterations``-iteration solve under the protocol (CUDA graph: 3 warm, 10 timed replays)."""
    import warp as wp

    task, model = prep.task, prep.loaded.model
    with step(log, f"building the {task.solver} trajectory solver", compiles=True) as built:
        solver, q_in, out = build(prep)
    if log:
        log(f"superblocks of {solver.kb} frames, width {solver.block_width}")
    with step(log, f"first solve ({task.iterations} LM iterations)", compiles=True) as first:
        solver.step(q_in, out, iterations=task.iterations)
        wp.synchronize_device(model.device)
    settle(solver, log)  # a background compile lands first: the timed solves run the configuration chosen
    with step(log, f"timing {TIMED} solves"):
        timed = timing.measure(lambda: solver.step(q_in, out, iterations=task.iterations), model.device, timed=TIMED)
    joint_q = out.numpy().copy()
    costs = solver.compute_costs(out).numpy().copy()
    return TrajectoryResult(prep, joint_q, costs, timed, built.seconds, first.seconds, solver, str(model.device),
                            built.compiled + first.compiled)


def _stats(v) -> dict:
    v = np.asarray(v, np.float64).reshape(-1)
    return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())}


def tracking_errors(result: TrajectoryResult) -> tuple[np.ndarray, np.ndarray | None]:
    """Per row and end-effector: position error [m] and rotation error [rad] (``None`` without rotations)."""
    from newton_branch.adapters.ik import forward_kinematics

    prep = result.prep
    pose = forward_kinematics(prep.loaded.model, result.joint_q)[:, prep.bodies]
    pos = np.linalg.norm(pose[..., :3] - prep.positions, axis=-1)
    if prep.rotations is None:
        return pos, None
    dot = np.abs(np.sum(pose[..., 3:].astype(np.float64) * prep.rotations, axis=-1))
    return pos, 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def summary(result: TrajectoryResult) -> dict:
    """The JSON summary: tracking error per frame (median / p95 / max over frames, problems and
    end-effectors), smoothness (joint velocity and acceleration of one-coordinate joints), joint-limit
    violation, cost, time per solve, and the solver's configuration."""
    import warp as wp

    from newton_branch.adapters.trajectory import scalar_dof_coordinates

    from .scenes import versions

    prep, task = result.prep, result.prep.task
    model = prep.loaded.model
    P, T = task.problems, task.frames
    pos, rot = tracking_errors(result)
    coords = scalar_dof_coordinates(model)
    dofs = np.flatnonzero(coords >= 0)
    q = result.joint_q.reshape(P, T, -1)[:, :, coords[dofs]].astype(np.float64)
    vel = np.diff(q, axis=1) / task.dt
    acc = np.diff(q, n=2, axis=1) / task.dt**2 if T > 2 else np.zeros((P, 1, len(dofs)))
    lo, hi = model.joint_limit_lower.numpy()[dofs], model.joint_limit_upper.numpy()[dofs]
    violation = np.maximum(0.0, np.maximum(q - hi, lo - q))
    solver = result.solver
    out = {
        "robot": task.robot.name, "dofs": int(model.joint_dof_count), "frames": T, "problems": P, "dt": task.dt,
        "waypoints": task.waypoints, "seed": task.seed, "scale": task.scale, "end_effectors": prep.links,
        "iterations": task.iterations, "solver": task.solver, "device": result.device, "device_name": wp.get_device(result.device).name,
        "kb": int(solver.kb), "block_width": int(solver.block_width), "weights": {k: task.weight(k) for k in DEFAULT_WEIGHTS},
        "position_error": _stats(pos), "rotation_error": _stats(rot) if rot is not None else None,
        "position_error_per_frame_max": pos.reshape(P, T, -1).max(axis=(0, 2)).tolist(),
        "joint_velocity_rms": float(np.sqrt(np.mean(vel**2))) if vel.size else 0.0, "joint_velocity_max": float(np.abs(vel).max()) if vel.size else 0.0,
        "joint_acceleration_rms": float(np.sqrt(np.mean(acc**2))) if acc.size else 0.0,
        "limit_violation_max": float(violation.max()) if violation.size else 0.0,
        "cost_mean": float(np.mean(result.costs)), "costs": result.costs.tolist(),
        "time_per_solve_s": result.timing.median_ms * 1e-3, "timing": result.timing.describe(),
        "construct_seconds": result.construct_seconds, "first_call_seconds": result.first_call_seconds,
        "warp_modules_compiled": result.modules_compiled, "kernel_cache": "warm" if result.modules_compiled == 0 else "cold",
        "versions": versions(), "date": time.strftime("%Y-%m-%d"),
    }
    out.update(objective_summary(result, vel))
    if hasattr(solver, "time"):
        out["time"], out["schedule"] = solver.time, solver.schedule_kind
        out["configuration"] = {k: v for k, v in solver.configuration.items() if k != "structure"}
        rep = solver.report()
        out["plan"] = rep["plan"]
        out.update({k: rep[k] for k in ("workspace_bytes", "compile_seconds", "modules_compiled", "modules_cached")})
    return out


def velocity_limit_report(prep: Prepared, vel: np.ndarray) -> list[dict]:
    """Per one-coordinate dof with a velocity limit (the hinge's: ``task.velocity_limits``, else the robot
    file's; none when neither sets one): ``joint``, ``limit``, ``max`` (of ``|v|`` over frames and problems),
    ``ratio`` (max / limit) and ``margin`` (limit - max) [rad/s or m/s]; ``vel (P, T-1, scalar dofs)``."""
    from newton_branch.adapters.trajectory import scalar_dof_coordinates, velocity_limits

    model = prep.loaded.model
    try:
        limits = velocity_limits(model, prep.task.velocity_limits)
    except ValueError:
        return []
    dofs = np.flatnonzero(scalar_dof_coordinates(model) >= 0)
    peak = np.abs(vel).max(axis=(0, 1)) if vel.size else np.zeros(len(dofs))
    return [{"joint": name, "limit": float(limits[d]), "max": float(m), "ratio": float(m / limits[d]), "margin": float(limits[d] - m)}
            for d, name, m in zip(dofs, joint_labels(prep.loaded, dofs), peak) if np.isfinite(limits[d])]


def objective_summary(result: TrajectoryResult, vel: np.ndarray) -> dict:
    """The summary keys of the optional terms: ``velocity_limits`` (``velocity_limit_report``) and
    ``velocity_limit_ratio_max``, ``joint_jerk_rms`` [rad/s^3 or m/s^3], ``anchor_error_max`` [rad or m]
    (anchored frames against the waypoint path) and ``gravity_torque`` {rms, max} [N m or N] (with that term)."""
    from newton_branch.adapters.trajectory import gravity_torques, scalar_dof_coordinates

    prep, task = result.prep, result.prep.task
    model = prep.loaded.model
    P, T = task.problems, task.frames
    report = velocity_limit_report(prep, vel)
    coords = scalar_dof_coordinates(model)
    q = result.joint_q.reshape(P, T, -1)[:, :, coords[coords >= 0]].astype(np.float64)
    jerk = np.diff(q, n=3, axis=1) / task.dt**3 if T > 3 else np.zeros(0)
    out = {"anchors": list(task.anchors), "velocity_limits": report, "velocity_limit_ratio_max": max((r["ratio"] for r in report), default=None),
           "joint_jerk_rms": float(np.sqrt(np.mean(jerk**2))) if jerk.size else 0.0}
    if task.anchors:
        path = prep.target_q.reshape(P, T, -1)[:, :, coords[coords >= 0]]
        out["anchor_error_max"] = float(np.abs(q[:, list(task.anchors)] - path[:, list(task.anchors)]).max())
    if task.weight("gravity_torque") > 0:
        tau = gravity_torques(model, result.joint_q)
        out["gravity_torque"] = {"rms": float(np.sqrt(np.mean(tau[:, coords >= 0] ** 2))), "max": float(np.abs(tau).max())}
    return out


def objective_lines(s: dict) -> list[str]:
    """The summary's lines for the optional terms that are on (``objective_summary``): how far the result is
    from each velocity limit, the jerk, the anchors' deviation and the gravity torques."""
    w, lines = s["weights"], []
    if w["velocity_limit"] > 0:
        lines.append(f"{'velocity limits':26}{'joint':<22}{'limit':>8}{'max |v|':>10}{'max/limit':>11}{'margin':>9}  "
                     f"[rad/s or m/s]; hinge weight {w['velocity_limit']:g}")
        lines += [f"{'':26}{r['joint']:<22}{r['limit']:>8.3g}{r['max']:>10.4g}{r['ratio']:>11.4f}{r['margin']:>9.3g}" for r in s["velocity_limits"]]
        worst = max(s["velocity_limits"], key=lambda r: r["ratio"])
        verdict = "every joint within its limit" if worst["ratio"] <= 1.0 else f"over by up to {100 * (worst['ratio'] - 1):.2f}%"
        lines.append(f"{'':26}{verdict} (closest: {worst['joint']} at {100 * worst['ratio']:.2f}% of {worst['limit']:g})")
    if w["jerk"] > 0:
        lines.append(f"{'jerk':26}rms {s['joint_jerk_rms']:.3g} [rad/s^3 or m/s^3]; weight {w['jerk']:g}")
    if "anchor_error_max" in s:
        lines.append(f"{'anchors':26}max {s['anchor_error_max']:.3g} [rad or m] from the waypoint path; weight {w['anchor']:g}")
    if "gravity_torque" in s:
        g = s["gravity_torque"]
        lines.append(f"{'gravity torque':26}rms {g['rms']:.3g}, max {g['max']:.3g} [N m or N]; weight {w['gravity_torque']:g}")
    return lines


def write(result: TrajectoryResult, npz_path) -> tuple[str, str]:
    """``npz_path``: ``joint_q (P, T, C)``, ``target_q``, ``target_positions (P, T, E, 3)``, optional
    ``target_rotations``, ``links``; the JSON summary beside it."""
    import json
    from pathlib import Path

    prep, task = result.prep, result.prep.task
    P, T = task.problems, task.frames
    path = Path(npz_path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {"joint_q": result.joint_q.reshape(P, T, -1), "target_q": prep.target_q.reshape(P, T, -1),
              "target_positions": prep.positions.reshape(P, T, len(prep.links), 3), "links": np.array(prep.links)}
    if prep.rotations is not None:
        arrays["target_rotations"] = prep.rotations.reshape(P, T, len(prep.links), 4)
    np.savez(path, **arrays)
    js = path.with_suffix(".json")
    js.write_text(json.dumps(summary(result), indent=2) + "\n")
    return str(path), str(js)


MATPLOTLIB_MISSING = ('{option} needs matplotlib, which is not installed: pip install matplotlib '
                      '(in a checkout: pip install -e ".[bench]")')


def require_matplotlib(option: str = "plot") -> None:
    """Raise before any work where matplotlib is missing (``newton-branch traj --plot`` checks first).

    Raises:
        ValueError: Naming ``option`` and the install command.
    """
    import importlib.util

    try:
        found = importlib.util.find_spec("matplotlib") is not None
    except ValueError:  # a module object without a spec in sys.modules (a stub)
        found = False
    if not found:
        raise ValueError(MATPLOTLIB_MISSING.format(option=option))


def plot(result: TrajectoryResult, png_path, problem: int = 0) -> str:
    """A PNG of one solved trajectory: its joint coordinates against time (top, one labelled curve per
    one-coordinate joint, the waypoints marked), with the velocity-limit hinge on each limited joint's
    velocity as a fraction of its limit (middle, the limits at +-1), and each end-effector's position error
    against time (bottom).

    Raises:
        ValueError: Without matplotlib (``require_matplotlib``).
    """
    require_matplotlib()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from newton_branch.adapters.trajectory import scalar_dof_coordinates

    prep, task = result.prep, result.prep.task
    T = task.frames
    coords = scalar_dof_coordinates(prep.loaded.model)
    dofs = np.flatnonzero(coords >= 0)
    names = joint_labels(prep.loaded, dofs)
    t = np.arange(T) * task.dt
    rows = slice(problem * T, (problem + 1) * T)
    pos, _ = tracking_errors(result)
    limited = velocity_limit_report(prep, np.zeros((1, 1, len(dofs)))) if task.weight("velocity_limit") > 0 else []
    fig, axes = plt.subplots(3 if limited else 2, 1, figsize=(10, 9.5 if limited else 6.5), sharex=True)
    a, b = axes[0], axes[-1]
    colors = {}
    for d, name in zip(coords[dofs], names):
        colors[name] = a.plot(t, result.joint_q[rows][:, d], lw=1.0, label=name)[0].get_color()
    if limited:
        v_ax, by_name = axes[1], dict(zip(names, coords[dofs]))
        for r in limited:
            q = result.joint_q[rows][:, by_name[r["joint"]]].astype(np.float64)
            v_ax.plot(t[:-1] + 0.5 * task.dt, np.diff(q) / task.dt / r["limit"], lw=1.0, color=colors[r["joint"]])
        for y in (-1.0, 1.0):
            v_ax.axhline(y, color="k", ls="--", lw=0.8)
        v_ax.set_ylabel("joint velocity / its limit")
        v_ax.set_title(f"velocity limits (hinge weight {task.weight('velocity_limit'):g}; dashed: the limits)", fontsize=9)
    for w in waypoint_frames(T, task.waypoints) * task.dt:
        a.axvline(w, color="0.8", lw=0.8, zorder=0)
    a.set_ylabel("joint coordinate [rad or m]")
    a.legend(fontsize=6, ncol=max(1, (len(names) + 11) // 12), loc="center left", bbox_to_anchor=(1.01, 0.5), title="joint",
             title_fontsize=7)
    a.set_title(f"{task.robot.name}: problem {problem}, {T} frames at {1 / task.dt:.0f} Hz, {task.solver}")
    for e, link in enumerate(prep.links):
        b.plot(t, pos[rows, e] * 1e3, lw=1.0, label=link)
    b.set_ylabel("position error [mm]")
    b.set_xlabel("time [s] (grey: waypoints)")
    b.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), title="end-effector", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)
    return str(png_path)



def joint_labels(loaded: LoadedRobot, dofs) -> list[str]:
    """The joint name of each of ``dofs`` (Newton dof indices): the label's last path component
    (``fr3_joint1`` for ``fr3/fr3_joint1``), with the axis index for a joint of several dofs."""
    full = loaded.articulation
    out = []
    for d in dofs:
        b = next(b for b in range(full.n_bodies) if full.dof_start[b] <= d < full.dof_start[b] + full.dof_width[b])
        name = full.joint_names[b].rsplit("/", 1)[-1]
        out.append(name if full.dof_width[b] == 1 else f"{name}[{d - full.dof_start[b]}]")
    return out


def tracking_note(s: dict) -> str:
    """What the tracking error of a summary ``s`` means: the targets are forward kinematics of the
    waypoint path, so they are reachable and the error is the price of the smoothness penalties (the
    velocity term slows every joint) or of a binding velocity limit for a converged solve; where it is largest,
    and how to track closer."""
    med, worst = s["position_error"]["median"], int(np.argmax(s["position_error_per_frame_max"]))
    w = s["weights"]
    if med < 1e-3:
        return f"tracks the reachable targets within 1 mm (median); largest at frame {worst}"
    if w.get("velocity_limit", 0.0) > 0 and (s.get("velocity_limit_ratio_max") or 0.0) >= 0.99:
        return (f"a velocity limit binds (max |v| at {100 * s['velocity_limit_ratio_max']:.1f}% of its limit): the error is the limits' "
                f"price and a binding hinge converges slowly (docs/trajectory.md), largest at frame {worst}; more --iterations or "
                f"a smaller --velocity-limit weight track closer")
    return (f"expected: the targets are reachable, so the error is the smoothness penalties' price (velocity weight "
            f"{w['velocity']:g}, acceleration {w['acceleration']:g}), largest at frame {worst}; "
            f"a smaller --velocity-weight tracks closer (0 and --acceleration-weight 0: no smoothing)")


def robot_source(path: str, floating: bool, end_effectors) -> RobotSource:
    """The ``RobotSource`` of a robot file (a scene's resolved ``robot``): its shipped name where it is one
    of ``newton_branch.assets`` (so the velocity-only robots keep their rule), else its stem."""
    from pathlib import Path

    from .scene_common import shipped_name

    shipped = shipped_name(path)
    return RobotSource(path=path, name=shipped or Path(path).stem, floating=floating,
                       end_effectors=tuple(end_effectors) if end_effectors else None, shipped=shipped is not None)


def from_scene(scene) -> TrajectoryTask:
    """The trajectory task of a scene with ``frames`` (``apps.scene_files.Scene``)."""
    return TrajectoryTask(robot=robot_source(scene.robot, scene.floating, scene.end_effectors), frames=scene.frames,
                          problems=scene.batch or 1, floating=scene.floating, end_effectors=scene.end_effectors,
                          waypoints=scene.waypoints, seed=scene.seed, scale=scene.scale, rotations=scene.rotations,
                          iterations=scene.iterations, solver=scene.solver, options=dict(scene.solver_options),
                          weights={k: v for k, v in scene.objectives.items() if k in DEFAULT_WEIGHTS},
                          anchors=scene.objectives.get("anchors", ()), velocity_limits=scene.objectives.get("velocity_limits"))


def regress_row(result: TrajectoryResult) -> dict:
    """The keys ``scene_gate.format_table`` prints, from a trajectory result (``success_rate``: not defined)."""
    pos, rot = tracking_errors(result)
    return {"batch": result.prep.task.problems, "position_error_max": float(pos.max()),
            "rotation_error_max": float(rot.max()) if rot is not None else None, "success_rate": None,
            "cost_total": float(np.sum(result.costs)), "summary": summary(result)}


def gate(branch: TrajectoryResult, native: TrajectoryResult) -> tuple[bool, str]:
    """``gate_verdict`` of ``branch`` against ``native`` as ``(passed, reason)``."""
    v = gate_verdict(branch.costs, native.costs, branch.solver)
    return v["passed"], describe(v)
