"""What a scene file says: its keys, the shipped scenes, and :class:`Scene` (one batched IK or trajectory job)
with every check that needs no model.

A scene names a robot (shipped name, file or Newton asset: ``apps.robots.resolve``), its end-effectors,
targets (perturbed FK or a ``.npz`` file), the batch, starts, iterations and an ``"ik"`` solver of the
registry with its ``[solver_options]``; ``frames = T`` makes it a trajectory scene, ``kind = "contact"``
a contact scene (``apps.contact``). docs/scenes.md lists every key and default. Shipped scenes
(``newton_branch.scenes``) are found by name too. The checks that need the robot run in
``apps.scenes.prepare``, before any solver kernel exists.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from newton_branch.adapters.ik import BRANCH_OPTIONS, JACOBIAN_MODES, NATIVE_OPTIONS, SCHEDULES
from newton_branch.tuning.configs import AUTO, ORDERS

from .scene_common import SceneError, _check_keys, _typed, resolve_robot
from .trajectory_terms import DEFAULT_WEIGHTS, check_terms

SCENE_KEYS = ("name", "robot", "floating", "end_effectors", "batch", "starts", "iterations", "solver", "locked_joints",
              "targets", "solver_options", "posture", "frames", "waypoints", "objectives")
TRAJECTORY_OPTIONS = {"branch": ("time", "schedule", "schedule_options", "specialize", "tuning_cache", "compile"), "native": ()}
TRAJECTORY_ONLY_IK = ("starts", "locked_joints", "posture")  # single-frame keys a trajectory scene (frames = T) refuses
TARGET_KEYS = ("source", "seed", "scale", "rotations")
POSTURE_KEYS = ("weight", "rest")
OBJECTIVE_DATA = ("anchors", "velocity_limits")  # the [objectives] keys that are not weights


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
            check_npz(self.targets, f"{where}: targets file {self.targets}")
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


def check_npz(path: str, where: str) -> None:
    """A targets file must be a ``.npz`` archive: say so (``np.load`` would answer with its ``allow_pickle`` message)."""
    import zipfile

    if os.path.isfile(path) and not zipfile.is_zipfile(path):
        raise SceneError(f"{where} is not a .npz archive (numpy.savez): give arrays 'positions' (n, E, 3), optional "
                         f"'rotations' (n, E, 4) and 'links' (E,)")
