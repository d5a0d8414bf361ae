"""Robots to Newton models and articulations: a shipped robot's name, a URDF or MJCF file, or an asset
bundled with Newton.

One lookup rule serves the command line, the scenes, the benchmarks and the tests (``resolve``): an existing
file (absolute, or relative to ``base``: a scene's folder, else the working directory); else a shipped
robot's name (``newton_branch.assets``: ``ur10``, ``g1``, ...; it brings the paper's free root and
end-effectors); else the name of an asset bundled with Newton (``quadruped.urdf``, ``nv_humanoid.xml``, ...).
Otherwise a ``ValueError`` says what was looked for. Fixed joints are collapsed into their parents (one body
per moving joint, as in the paper's robots); geometry is dropped unless asked for (planning and IK need none,
and the shipped robots carry no meshes).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from newton_branch import assets

BUNDLED_DEFAULT = "quadruped.urdf"
"""Newton's bundled asset used when no robot is given (ships inside the newton wheel)."""

ROBOT_EXTENSIONS = (".urdf", ".xml", ".mjcf")


@dataclass(frozen=True)
class RobotSource:
    """Where a robot comes from, and its defaults.

    Attributes:
        path: The robot file.
        name: The shipped name, else the file's stem.
        floating: Whether the paper's robot has a free root (shipped robots; ``False`` for files).
        end_effectors: Default end-effector links (shipped robots), or ``None`` for the tree's leaves.
        shipped: Whether it is one of ``newton_branch.assets``.
    """

    path: str
    name: str
    floating: bool = False
    end_effectors: tuple[str, ...] | None = None
    shipped: bool = False


@dataclass
class LoadedRobot:
    """A robot loaded for planning and solving.

    Attributes:
        path: The file read.
        model: The finalized ``newton.Model`` (CPU unless a device was given).
        articulation: Its ``br.Articulation``.
        source: How it was found (``RobotSource``).
    """

    path: str
    model: object
    articulation: object
    source: RobotSource | None = None


def _bundled(name: str) -> str | None:
    if os.sep in name or "/" in name:
        return None
    import newton.examples

    try:
        path = newton.examples.get_asset(name)
    except Exception:  # noqa: BLE001 - not a bundled asset
        return None
    return path if path and os.path.isfile(path) else None


def resolve(robot: str | os.PathLike | None, base: str | os.PathLike | None = None) -> RobotSource:
    """The robot ``robot`` names, by the lookup rule of the module docstring (``None``: Newton's
    bundled ``quadruped.urdf``).

    Raises:
        ValueError: For a name that is neither shipped nor bundled (listing the shipped names) or a
            path that does not exist (saying where it looked).
    """
    robot = BUNDLED_DEFAULT if robot is None else os.fspath(robot)
    path = Path(robot).expanduser()
    tried = [path] if path.is_absolute() else [Path(base or Path.cwd()) / path]
    for p in tried:
        if p.is_file():
            return RobotSource(str(p), p.stem)
    if robot in assets.ROBOTS:
        r = assets.entry(robot)
        return RobotSource(str(r.path), r.name, r.floating, r.end_effectors, shipped=True)
    bundled = _bundled(robot)
    if bundled:
        return RobotSource(bundled, Path(bundled).stem)
    if os.sep in robot or "/" in robot or path.suffix.lower() in ROBOT_EXTENSIONS:
        raise ValueError(f"robot file {robot!r} does not exist (looked at {', '.join(map(str, tried))}"
                         f"{'' if os.sep in robot or '/' in robot else ' and among the assets bundled with Newton'})")
    raise ValueError(f"no robot named {robot!r}: the shipped robots are {', '.join(assets.names())}; or give a URDF/MJCF "
                     f"file path, or the name of an asset bundled with Newton (e.g. {BUNDLED_DEFAULT!r})")


def resolve_robot_path(robot: str | None) -> str:
    """The file of ``robot`` (``resolve(robot).path``)."""
    return resolve(robot).path


def _without_geometry(root: ET.Element, mjcf: bool) -> None:
    """Drop visual and collision geometry: URDF ``<visual>``/``<collision>``; MJCF mesh assets and the geoms
    that use them (bodies keep their ``<inertial>``; planning and IK read joints and frames only)."""
    if not mjcf:
        for link in root.iter("link"):
            for tag in ("visual", "collision"):
                for el in link.findall(tag):
                    link.remove(el)
        return
    meshes = set()
    for parent in root.iter():
        for child in list(parent):
            if child.tag == "mesh" and parent.tag == "asset":
                meshes.add(child.get("name") or Path(child.get("file", "")).stem)
                parent.remove(child)
    for parent in root.iter():
        for child in list(parent):
            if child.tag == "geom" and (child.get("type") == "mesh" or child.get("mesh") is not None):
                parent.remove(child)


def robot_xml(path: str, geometry: bool = False) -> tuple[str, bool]:
    """The text of a robot file, checked (extension, XML, root element), without geometry unless
    ``geometry``; and whether it is an MJCF. What Newton's importers (and MuJoCo's) are given.

    Raises:
        ValueError: For an unknown extension, malformed XML or a wrong root element.
    """
    ext = os.path.splitext(path)[1].lower()
    if ext not in ROBOT_EXTENSIONS:
        raise ValueError(f"robot file {path!r}: unknown extension {ext!r}; expected .urdf, .xml or .mjcf")
    try:
        tree = ET.parse(path)
    except ET.ParseError as exc:
        raise ValueError(f"robot file {path!r} is not well-formed XML: {exc}") from None
    root = tree.getroot()
    mjcf = ext != ".urdf"
    expected = "mujoco" if mjcf else "robot"
    if root.tag != expected:
        kind = "MJCF" if mjcf else "URDF"
        raise ValueError(f"robot file {path!r}: a {kind}'s root element is <{expected}>, found <{root.tag}>")
    if geometry:
        return Path(path).read_text(), mjcf
    _without_geometry(root, mjcf)
    return ET.tostring(root, encoding="unicode"), mjcf


def load_robot(robot: str | None = None, floating: bool | None = None, device: str = "cpu", geometry: bool = False,
               base: str | os.PathLike | None = None) -> LoadedRobot:
    """Load ``robot`` (a shipped name, a path or a Newton bundled asset) into a Newton model and an articulation.

    Args:
        robot: See ``resolve``.
        floating: Give the root a free joint where the file has none (URDF roots are fixed otherwise);
            ``None``: the shipped robot's default (``False`` for files).
        device: Warp device for the model.
        geometry: Load visual/collision geometry; not needed for planning or IK.
        base: Folder for relative paths.

    Raises:
        ValueError: For a missing, unreadable or malformed file (the parser's reason included), or a
            ``device`` this machine lacks (listing the ones it has), before the file is read.
        NotImplementedError: For a loop-closing joint.
    """
    import newton

    import newton_branch as br
    from newton_branch.runtime.devices import check_device

    device = check_device(device, "device")
    source = resolve(robot, base)
    path = source.path
    floating = source.floating if floating is None else bool(floating)
    text, mjcf = robot_xml(path, geometry)
    builder = newton.ModelBuilder()
    try:
        add = builder.add_mjcf if mjcf else builder.add_urdf
        add(path if geometry else text, floating=True if floating else None, collapse_fixed_joints=True)  # a path: meshes resolve beside it
        model = builder.finalize(device=device)
    except Exception as exc:  # noqa: BLE001 - importer errors come in many types
        raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
    if model.body_count == 0:
        raise ValueError(f"robot file {path!r} has no bodies")
    return LoadedRobot(path, model, br.Articulation.from_newton(model), source)
