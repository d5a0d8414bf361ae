"""Robots to Newton models and articulations: a shipped robot's name, a URDF or MJCF file, or an asset
bundled with Newton.

One lookup rule serves the command line, the scenes, the benchmarks and the tests (``resolve``): an existing
file (absolute, or relative to ``base``: a scene's folder, else the working directory); else a shipped
robot's name (``newton_branch.assets``: ``ur10``, ``g1``, ...; it brings the paper's free root and
end-effectors); else the name of an asset bundled with Newton (``quadruped.urdf``, ``nv_humanoid.xml``, ...).
Otherwise a ``ValueError`` says what was looked for. Fixed joints are collapsed into their parents (one body
per moving joint, as in the paper's robots); geometry is dropped unless asked for (planning and IK need none,
and the shipped robots carry no meshes). ``resolve`` and ``link_names`` read files only (no Newton import), so
the commands refuse a wrong name in well under a second; ``add_robot`` folds Newton's warning per missing mesh
file into one ``MissingMeshWarning`` per robot file.
"""

from __future__ import annotations

import importlib.util
import os
import warnings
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


def bundled_assets_dir() -> Path | None:
    """The folder of the assets bundled with Newton (``newton.examples.get_asset_directory()``), found
    without importing Newton (seconds); ``None`` where Newton is not installed."""
    spec = importlib.util.find_spec("newton")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations))).resolve() / "examples" / "assets"


def _bundled(name: str) -> str | None:
    if os.sep in name or "/" in name:
        return None
    folder = bundled_assets_dir()
    path = folder / name if folder is not None else None
    return str(path) if path is not None and path.is_file() else None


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


def link_names(path: str, floating: bool) -> list[str]:
    """The links of a robot file that stay bodies once Newton collapses its fixed joints, read from the text
    (no Newton import): a URDF's links whose joint from the parent moves, an MJCF's bodies with a joint or a
    ``<freejoint>``, and the root where ``floating`` gives it a free joint. The names ``--ee`` and
    ``end_effectors`` accept (their labels' last part); ``tests/test_cli_input.py`` checks them against Newton.

    Raises:
        ValueError: As ``robot_xml`` for a file that cannot be read.
    """
    text, mjcf = robot_xml(path, geometry=True)
    root = ET.fromstring(text)
    if not mjcf:
        moved = {j.find("child").get("link"): j.get("type") for j in root.findall("joint") if j.find("child") is not None}
        return [name for link in root.findall("link") if (name := link.get("name"))
                and (moved.get(name, "fixed") != "fixed" or (floating and name not in moved))]
    out = []

    def walk(element, top: bool) -> None:
        for body in element.findall("body"):
            if body.find("joint") is not None or body.find("freejoint") is not None or (top and floating):
                out.append(body.get("name"))
            walk(body, False)

    walk(root.find("worldbody") if root.find("worldbody") is not None else root, True)
    return [n for n in out if n]


def check_links(source: RobotSource, links, floating: bool | None = None, what: str = "end-effector link") -> None:
    """Refuse a link name ``source``'s file lacks, listing those it has (``link_names``), before any import.

    Raises:
        ValueError: ``"<what> '<link>': <robot> has no link of that name; its links: ..."``.
    """
    names = link_names(source.path, source.floating if floating is None else bool(floating))
    for link in links or ():
        if str(link).rsplit("/", 1)[-1] not in names:
            raise ValueError(f"{what} {link!r}: {source.name} has no link of that name; its links (fixed-joint links merged into "
                             f"their parents): {', '.join(names)}")


class MissingMeshWarning(UserWarning):
    """A robot file's mesh files are not beside it: one warning per file instead of Newton's one per mesh,
    saying which links are left without a collision shape and which keep their primitives."""


MISSING_ASSET = "Asset file "  # Newton's warning per mesh file it cannot find: "Asset file PATH does not exist"
_PASSED_ON: dict = {}  # the registry of the warnings add_robot passes on: each shown once per place, as Python's default does
_NOTED: set[str] = set()  # the robot files whose MissingMeshWarning was given


def _shapes_per_link(path: str, mjcf: bool) -> dict[str, list[tuple[str, str | None]]]:
    """Per URDF link (or MJCF body): its collision geometries as ``(kind, mesh file or None)``; an MJCF's geoms
    all count (its importer makes every geom a shape)."""
    root = ET.parse(path).getroot()
    out: dict[str, list[tuple[str, str | None]]] = {}
    if not mjcf:
        for link in root.findall("link"):
            shapes = out.setdefault(link.get("name"), [])
            for geom in (g for c in link.findall("collision") for g in c.findall("geometry/*")):
                shapes.append((geom.tag, geom.get("filename")))
        return out
    files = {m.get("name") or Path(m.get("file", "")).stem: m.get("file") for m in root.iter("mesh") if m.get("file")}
    for body in root.iter("body"):
        out[body.get("name")] = [("mesh" if g.get("mesh") else g.get("type", "sphere"), files.get(g.get("mesh")))
                                 for g in body.findall("geom")]
    return out


def missing_mesh_note(path: str, mjcf: bool, missing: set[str]) -> str:
    """One line on a robot file whose ``missing`` mesh files Newton skipped: how many, the links left without a
    collision shape, and the primitives that remain (e.g. the G1's feet: spheres)."""
    left, kept, gone = [], {}, {Path(m).name for m in missing}
    for link, shapes in _shapes_per_link(path, mjcf).items():
        real = [kind for kind, file in shapes if kind != "mesh" or Path(file or "").name not in gone]
        if shapes and not real:
            left.append(link)
        for kind in real:
            kept.setdefault(kind, []).append(link)
    primitives = "; ".join(f"{kind} on {', '.join(dict.fromkeys(links))}" for kind, links in kept.items()) or "none"
    return (f"{Path(path).name}: its {len(missing)} mesh files are not shipped (newton_branch/assets/robots/README.md), so these "
            f"links have no collision shape: {', '.join(left) or 'none'}; the file's primitives collide: {primitives}")


def add_robot(builder, path: str, mjcf: bool, **kwargs) -> None:
    """``builder.add_mjcf`` or ``builder.add_urdf`` of the file ``path`` (its meshes resolve beside it), with
    Newton's ``Asset file ... does not exist`` warning per missing mesh file folded into one
    ``MissingMeshWarning`` (``missing_mesh_note``), given once per file and process; every other warning
    passes through unchanged."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (builder.add_mjcf if mjcf else builder.add_urdf)(path, **kwargs)
    missing = set()
    for w in caught:
        text = str(w.message)
        if text.startswith(MISSING_ASSET) and text.endswith(" does not exist"):
            missing.add(text[len(MISSING_ASSET) : -len(" does not exist")])
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, registry=_PASSED_ON, source=w.source)
    if missing and path not in _NOTED:  # once per file and process: a scene imports its robot more than once
        _NOTED.add(path)
        warnings.warn(missing_mesh_note(path, mjcf, missing), MissingMeshWarning, stacklevel=2)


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
        if geometry:  # a path: meshes resolve beside it
            add_robot(builder, path, mjcf, floating=True if floating else None, collapse_fixed_joints=True)
        else:
            (builder.add_mjcf if mjcf else builder.add_urdf)(text, floating=True if floating else None, collapse_fixed_joints=True)
        model = builder.finalize(device=device)
    except Exception as exc:  # noqa: BLE001 - importer errors come in many types
        raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
    if model.body_count == 0:
        raise ValueError(f"robot file {path!r} has no bodies")
    return LoadedRobot(path, model, br.Articulation.from_newton(model), source)
