"""Scene configs (TOML) for batched multi-start IK, their validation, and the runner behind
``newton-branch ik``, ``run`` and ``regress``.

A scene names a robot (shipped name, file or Newton asset: ``apps.robots.resolve``), its end-effectors,
targets (perturbed FK or a ``.npz`` file), the batch, starts, iterations and an ``"ik"`` solver of the
registry with its ``[solver_options]``; ``frames = T`` makes it a trajectory scene, ``kind = "contact"``
a contact scene (``apps.contact``). docs/scenes.md lists every key and default. Shipped scenes
(``newton_branch.scenes``) are found by name too.

Every check that needs no model runs on parsing (:func:`load_scene`, :class:`Scene`), the rest in
:func:`prepare` right after the robot is loaded: both before any solver kernel exists.
"""

from __future__ import annotations

import dataclasses
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from newton_branch.adapters.ik import (
    BRANCH_OPTIONS,
    JACOBIAN_MODES,
    NATIVE_OPTIONS,
    SCHEDULES,
    SUCCESS_POSITION,
    SUCCESS_ROTATION,
)
from newton_branch.apps.robots import LoadedRobot, load_robot
from newton_branch.tuning.configs import AUTO, ORDERS

from . import timing
from .compiling import settle
from .progress import plural, step
from .scene_common import GateRow, SceneError, _as_tuple, _check_keys, _typed, resolve_robot, robot_name  # noqa: F401  (scenes.SceneError, ...)
from .trajectory_terms import DEFAULT_WEIGHTS, check_terms

SCENE_KEYS = ("name", "robot", "floating", "end_effectors", "batch", "starts", "iterations", "solver", "locked_joints",
              "targets", "solver_options", "posture", "frames", "waypoints", "objectives")
TRAJECTORY_OPTIONS = {"branch": ("time", "schedule", "schedule_options", "specialize", "tuning_cache", "compile"), "native": ()}
TRAJECTORY_ONLY_IK = ("starts", "locked_joints", "posture")  # single-frame keys a trajectory scene (frames = T) refuses
TARGET_KEYS = ("source", "seed", "scale", "rotations")
POSTURE_KEYS = ("weight", "rest")
OBJECTIVE_DATA = ("anchors", "velocity_limits")  # the [objectives] keys that are not weights
DEFAULT_JACOBIAN_MODE = "analytic"  # the runner's jacobian_mode unless solver_options set one (the benchmark's native reference)



def shipped_scenes_dir() -> Path:
    """The folder of the scenes shipped with the package (``newton_branch.scenes``)."""
    import newton_branch.scenes

    return Path(newton_branch.scenes.__file__).parent


def resolve_scene(scene: str | os.PathLike) -> Path:
    """A scene file: ``scene`` itself if it exists, else the shipped scene of that name (``g1`` or ``g1.toml``).

    Raises:
        SceneError: Listing the shipped scenes.
    """
    path = Path(scene)
    if path.is_file():
        return path
    shipped = shipped_scenes_dir() / (path.name if path.suffix == ".toml" else f"{path.name}.toml")
    if path.parent == Path(".") and shipped.is_file():
        return shipped
    names = ", ".join(p.stem for p in sorted(shipped_scenes_dir().glob("*.toml")))
    raise SceneError(f"scene {scene}: no such file, and no shipped scene of that name (shipped: {names})")


@dataclass(frozen=True)
class Scene:
    """A validated scene: one batched multi-start IK job (docs/scenes.md has every key and default).

    Attributes:
        name: Label of the output files; robot: the resolved robot file; source: the scene file, or ``None``.
        floating: Free root joint where the file has none; end_effectors: link names, or ``None`` for the leaves.
        batch: Problems ``n`` solved together (>= 1); starts, iterations: the multi-start protocol (paper: 17, 24).
        solver: An ``"ik"`` solver of ``newton_branch.registry``; solver_options: its options.
        locked_joints: Joint names or Newton joint indices held at the nominal pose.
        targets: ``"perturbed"`` or a ``.npz`` path (resolved); seed: seeds the perturbation and the start sampler.
        scale: Perturbation half-width per joint coordinate [rad or m]; rotations: rotation targets too.
        posture_weight: Weight of the posture objective on every one-coordinate dof, or ``None``.
        posture_rest: ``"nominal"`` or the rest ``joint_q`` (length ``joint_coord_count``).
        objectives: Trajectory scenes: the ``[objectives]`` table (``apps.trajectories.DEFAULT_WEIGHTS`` keys, ``anchors``,
            ``velocity_limits``).
    """

    name: str
    robot: str
    source: str | None = None
    floating: bool = False
    end_effectors: tuple[str, ...] | None = None
    batch: int | None = 16
    starts: int = 17
    iterations: int = 24
    solver: str = "branch"
    solver_options: dict = field(default_factory=dict)
    locked_joints: tuple = ()
    targets: str = "perturbed"
    seed: int = 0
    scale: float = 0.5
    rotations: bool = True
    posture_weight: float | None = None
    posture_rest: str | tuple = "nominal"
    frames: int | None = None
    waypoints: int | None = None
    objectives: dict = field(default_factory=dict)

    def __post_init__(self):
        where = self._where
        if self.frames is not None:
            self._check_trajectory(where)
            return
        if self.objectives:
            raise SceneError(f"{where}: [objectives] is for trajectory scenes (frames = T); single-frame IK takes [posture]")
        for key, minimum in (("batch", 1), ("starts", 1), ("iterations", 1)):
            value = getattr(self, key)
            if key == "batch" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise SceneError(f"{where}: {key} must be an integer >= {minimum}, got {value!r}")
        if not math.isfinite(self.scale) or self.scale < 0:
            raise SceneError(f"{where}: targets.scale must be a finite number >= 0, got {self.scale!r}")
        if self.posture_weight is not None and (not math.isfinite(self.posture_weight) or self.posture_weight <= 0):
            raise SceneError(f"{where}: posture.weight must be a finite number > 0, got {self.posture_weight!r}")
        if self.targets != "perturbed" and not self.targets.endswith(".npz"):
            raise SceneError(f"{where}: targets {self.targets!r}: give 'perturbed' or a .npz file of poses")
        if self.targets != "perturbed":
            _check_npz(self.targets, f"{where}: targets file {self.targets}")
        check_solver(self.solver, self.solver_options, where)

    def _check_trajectory(self, where: str) -> None:
        for key, value in (("frames", self.frames), ("batch", self.batch), ("iterations", self.iterations)):
            minimum = 2 if key == "frames" else 1
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise SceneError(f"{where}: {key} must be an integer >= {minimum}, got {value!r}")
        if self.waypoints is not None and (isinstance(self.waypoints, bool) or not isinstance(self.waypoints, int)
                                           or not 2 <= self.waypoints <= self.frames):
            raise SceneError(f"{where}: waypoints must be an integer in 2 .. frames ({self.frames}), got {self.waypoints!r}")
        if self.locked_joints or self.posture_weight is not None or self.targets != "perturbed":
            what = "locked_joints" if self.locked_joints else ("[posture]" if self.posture_weight is not None else "a targets file")
            raise SceneError(f"{where}: {what} is single-frame only; a trajectory scene (frames = {self.frames}) tracks perturbed waypoints")
        if not math.isfinite(self.scale) or self.scale <= 0:
            raise SceneError(f"{where}: targets.scale must be a finite number > 0, got {self.scale!r}")
        check_solver(self.solver, self.solver_options, where, kind="trajectory")
        terms = {k: v for k, v in self.objectives.items() if k not in OBJECTIVE_DATA}
        try:
            check_terms(self.frames, terms, self.objectives.get("anchors", ()), self.objectives.get("velocity_limits"))
        except ValueError as exc:
            raise SceneError(f"{where}: objectives: {exc}") from None

    @property
    def _where(self) -> str:
        return f"scene {self.source}" if self.source else "arguments"

    @property
    def kind(self) -> str:
        """``"trajectory"`` with ``frames``, else ``"ik"`` (a contact scene is ``apps.contact.ContactScene``)."""
        return "ik" if self.frames is None else "trajectory"

    def replace(self, **changes) -> Scene:
        """A copy with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)


def check_solver(solver: str, options: dict, where: str = "arguments", kind: str = "ik") -> None:
    """Raise ``SceneError`` for a solver name the registry lacks (listing the available ones) or an
    option the built-in solvers do not take (naming it). ``options`` are ``IKSolver`` keywords a scene
    may set (``jacobian_mode``, either built-in) and ``IKSolverBranch``'s own (``order``, ``schedule``
    (each also ``"auto"``), ``schedule_options``, ``specialize``, ``tuning_cache``: branch only); for
    ``kind="trajectory"``, ``TrajectoryIKBranch``'s ``time``, ``schedule``, ``schedule_options``,
    ``specialize`` and ``tuning_cache`` (branch only; native takes none)."""
    from newton_branch import registry

    names = registry.available(kind)
    trajectory = kind == "trajectory"
    if solver not in names:
        raise SceneError(f"{where}: unknown {'trajectory ' if trajectory else ''}solver {solver!r}; available: {', '.join(names)}")
    allowed = (TRAJECTORY_OPTIONS if trajectory else {"branch": BRANCH_OPTIONS, "native": NATIVE_OPTIONS}).get(solver)
    if allowed is None:
        return  # a plug-in: its factory checks its own options
    if trajectory:
        from newton_branch.adapters.trajectory import TIMES

        choices = {"time": (*TIMES, "auto"), "schedule": (*SCHEDULES, "auto")}
    else:
        choices = {"order": (*ORDERS, AUTO), "schedule": (*SCHEDULES, "auto"), "jacobian_mode": tuple(sorted(JACOBIAN_MODES))}
    for key, value in options.items():
        if key not in allowed:
            takes = f"it takes {', '.join(allowed)}" if allowed else "it takes none"
            raise SceneError(f"{where}: solver_options.{key} is not an option of {'trajectory ' if trajectory else ''}solver {solver!r}; {takes}")
        if key in choices and value not in choices[key]:
            raise SceneError(f"{where}: solver_options.{key} = {value!r}; choose one of {', '.join(choices[key])}")
        if key == "schedule_options" and not isinstance(value, dict):
            raise SceneError(f"{where}: solver_options.schedule_options must be a table, got {type(value).__name__}")
        if key == "tuning_cache" and not isinstance(value, str):
            raise SceneError(f"{where}: solver_options.tuning_cache must be a file path (string), got {type(value).__name__}")
        if key == "specialize" and not isinstance(value, bool):
            raise SceneError(f"{where}: solver_options.specialize must be true or false, got {value!r}")


# -- parsing --------------------------------------------------------------------------------------


def _string_list(table: dict, key: str, where: str, items=(str,)) -> tuple | None:
    value = _typed(table, key, list, where, "")
    if value is None:
        return None
    for i, v in enumerate(value):
        if not isinstance(v, items) or isinstance(v, bool):
            raise SceneError(f"{where}: {key}[{i}] must be {' or '.join(t.__name__ for t in items)}, got {v!r}")
    return tuple(value)


def load_scene(path: str | os.PathLike) -> Scene:
    """Parse and validate a scene file, or a shipped scene by name (see the module docstring for its keys).

    Raises:
        SceneError: Naming the file and the key: unknown keys, wrong types, unknown solver or option,
            a robot or targets file that does not exist, bad numbers.
    """
    path = resolve_scene(path)
    where = f"scene {path}"
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise SceneError(f"{where}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{where}: not valid TOML: {exc}") from None
    kind = _typed(data, "kind", str, where, "", "ik")
    if kind == "contact":
        from . import contact

        return contact.load(data, path)
    if kind != "ik":
        raise SceneError(f"{where}: kind = {kind!r}; give 'ik' (the default: single-frame or, with frames, trajectory IK) or 'contact'")
    data = {k: v for k, v in data.items() if k != "kind"}
    _check_keys(data, SCENE_KEYS, where)
    base = path.resolve().parent
    robot = _typed(data, "robot", str, where, "")
    if robot is None:
        raise SceneError(f"{where}: robot is required (a shipped robot's name, a robot file or a Newton bundled asset name)")
    source = resolve_robot(robot, base, where)
    targets = _typed(data, "targets", dict, where, "", {})
    _check_keys(targets, TARGET_KEYS, where, "targets.")
    target_source = _typed(targets, "source", str, where, "targets.", "perturbed")
    if target_source != "perturbed":
        file = Path(target_source) if Path(target_source).is_absolute() else base / target_source
        if not file.is_file():
            raise SceneError(f"{where}: targets.source {target_source!r}: no such file ({file})")
        target_source = str(file)
    options = _typed(data, "solver_options", dict, where, "", {})
    frames = _typed(data, "frames", int, where, "", None)
    if frames is not None:
        given = [k for k in TRAJECTORY_ONLY_IK if k in data]
        if given:
            raise SceneError(f"{where}: {given[0]} is single-frame only; a trajectory scene (frames = {frames}) has one start per "
                             f"problem and tracks perturbed waypoints")
    posture = _typed(data, "posture", dict, where, "", None)
    weight, rest = None, "nominal"
    if posture is not None:
        _check_keys(posture, POSTURE_KEYS, where, "posture.")
        weight = _typed(posture, "weight", (int, float), where, "posture.")
        if weight is None:
            raise SceneError(f"{where}: posture.weight is required in a [posture] table")
        rest = _typed(posture, "rest", (str, list), where, "posture.", "nominal")
        if isinstance(rest, str) and rest != "nominal":
            raise SceneError(f"{where}: posture.rest = {rest!r}; give 'nominal' or a list of joint coordinates")
        if isinstance(rest, list):
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in rest):
                raise SceneError(f"{where}: posture.rest must hold numbers only")
            rest = tuple(float(v) for v in rest)
        weight = float(weight)
    return Scene(
        name=_typed(data, "name", str, where, "", path.stem),
        robot=source.path,
        source=str(path),
        floating=_typed(data, "floating", bool, where, "", source.floating),
        end_effectors=_string_list(data, "end_effectors", where) or source.end_effectors,
        batch=_typed(data, "batch", int, where, "", None if target_source != "perturbed" else 16),
        starts=_typed(data, "starts", int, where, "", 17),
        iterations=_typed(data, "iterations", int, where, "", 24 if frames is None else 32),
        solver=_typed(data, "solver", str, where, "", "branch"),
        solver_options=dict(options),
        locked_joints=_string_list(data, "locked_joints", where, (str, int)) or (),
        targets=target_source,
        seed=_typed(targets, "seed", int, where, "targets.", 0),
        scale=float(_typed(targets, "scale", (int, float), where, "targets.", 0.5)),
        rotations=_typed(targets, "rotations", bool, where, "targets.", True),
        posture_weight=weight,
        posture_rest=rest,
        frames=frames,
        waypoints=_typed(data, "waypoints", int, where, "", None),
        objectives=_objectives(data, where),
    )


def _objectives(data: dict, where: str) -> dict:
    """The ``[objectives]`` table, typed: weights (numbers), ``anchors`` (frame ints), ``velocity_limits`` (a number or numbers)."""
    table = _typed(data, "objectives", dict, where, "", {})
    _check_keys(table, (*DEFAULT_WEIGHTS, *OBJECTIVE_DATA), where, "objectives.")
    out = {k: float(_typed(table, k, (int, float), where, "objectives.")) for k in table if k not in OBJECTIVE_DATA}
    if "anchors" in table:
        anchors = _typed(table, "anchors", list, where, "objectives.")
        if not all(isinstance(f, int) and not isinstance(f, bool) for f in anchors):
            raise SceneError(f"{where}: objectives.anchors must hold frame indices (ints), got {anchors!r}")
        out["anchors"] = tuple(anchors)
    if "velocity_limits" in table:
        v = _typed(table, "velocity_limits", (int, float, list), where, "objectives.")
        if isinstance(v, list) and not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise SceneError(f"{where}: objectives.velocity_limits must hold numbers only")
        out["velocity_limits"] = tuple(float(x) for x in v) if isinstance(v, list) else float(v)
    return out


def scene_paths(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """Scene files: each path itself, every ``*.toml`` of a folder (sorted), or a shipped scene by name."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.toml"))
            if not found:
                raise SceneError(f"no scene files (*.toml) in {p}")
            out.extend(found)
        else:
            out.append(resolve_scene(p))
    return out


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


def _check_npz(path: str, where: str) -> None:
    """A targets file must be a ``.npz`` archive: say so (``np.load`` would answer with its ``allow_pickle`` message)."""
    import zipfile

    if os.path.isfile(path) and not zipfile.is_zipfile(path):
        raise SceneError(f"{where} is not a .npz archive (numpy.savez): give arrays 'positions' (n, E, 3), optional "
                         f"'rotations' (n, E, 4) and 'links' (E,)")


def read_targets(scene: Scene) -> tuple[np.ndarray, np.ndarray | None, tuple[str, ...] | None]:
    """``positions (n, E, 3)``, ``rotations (n, E, 4)`` or ``None``, ``links`` or ``None`` of a targets
    file, checked (shapes, finite values, unit quaternions, ``batch <= n``) and cut to ``batch`` rows.

    Raises:
        SceneError: Naming the file and the array.
    """
    where = f"{scene._where}: targets file {scene.targets}"
    _check_npz(scene.targets, where)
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


# -- regression: branch against native under the matched-accuracy gate -------------------------------


def gate(branch: RunResult, native: RunResult) -> tuple[bool, str]:
    """``verify.ik.gate`` of ``branch`` against ``native`` (metrics and total cost) as ``(passed, reason)``; a
    failed verdict also says on how many problems branch trails and leads (``compare_problems``)."""
    from newton_branch.verify import ik as verify_ik

    g = verify_ik.gate(branch.metrics, native.metrics, branch.costs, native.costs)
    reason = g["reason"]
    if not g["passed"]:
        pp = g["per_problem"]
        reason += f" ({verify_ik.describe_problems(pp)}; worst: problem {pp['worst_problem']})"
    return g["passed"], reason


def format_table(rows: Sequence[GateRow]) -> str:
    """Fixed-width tables: per IK or trajectory scene the batch, position / rotation max error and success
    of both solvers, total costs and the gate; then, for contact scenes (``kind == "contact"``), the worlds,
    substeps, the most contact rows per world, branch's worst relative difference from native (the gate:
    2e-4), the sizes branch replaced and the gate."""
    ik_rows = [r for r in rows if r.kind != "contact"]
    contact_rows = [r for r in rows if r.kind == "contact"]
    out = []
    if ik_rows or not contact_rows:
        out.append(_table(("scene", "B", "pos max br/nat [mm]", "rot max br/nat [mrad]", "solved br/nat", "cost br/nat", "gate"),
                          [_ik_line(r) for r in ik_rows]))
    if contact_rows:
        out.append(_table(("contact scene", "worlds", "substeps", "rows max", "worst diff", "branch replaced", "gate"),
                          [_contact_line(r) for r in contact_rows]))
    return "\n\n".join(out)


def _verdict(r: GateRow) -> str:
    return "pass" if r.passed else "FAIL " + r.reason


def _ik_line(r: GateRow) -> tuple:
    if r.branch is None or r.native is None:
        return (r.scene, "-", "-", "-", "-", "-", f"ERROR {r.reason}")
    b, n = r.branch, r.native

    def pair(key, s=1.0, fmt="{:.3g}"):
        if b[key] is None:
            return "-"
        return f"{fmt.format(b[key] * s)} / {fmt.format(n[key] * s)}"

    return (r.scene, str(b["batch"]), pair("position_error_max", 1e3), pair("rotation_error_max", 1e3),
            pair("success_rate", 100, "{:.0f}%"), pair("cost_total"), _verdict(r))


def _contact_line(r: GateRow) -> tuple:
    if r.branch is None:
        return (r.scene, "-", "-", "-", "-", "-", f"ERROR {r.reason}")
    b = r.branch
    replaced = ", ".join(f"{n} dofs" for n in b.get("replaced", ())) or "none"
    return (r.scene, str(b["batch"]), str(b.get("substeps", "-")), str(b.get("rows_max", "-")), f"{b['worst']:.1e}", replaced,
            _verdict(r))


def _table(head: tuple, lines: list) -> str:
    widths = [max(len(head[i]), *(len(line[i]) for line in lines)) if lines else len(head[i]) for i in range(len(head) - 1)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths) + "  {}"
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths), "-" * 4)]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)
