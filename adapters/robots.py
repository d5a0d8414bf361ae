"""Robot files to Newton models and articulations: URDF or MJCF, bundled Newton assets, offline copies.

Fixed joints are collapsed into their parents (Newton's ``collapse_fixed_joints``), so the
articulation has one body per moving joint, as in the paper's robots.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass

BUNDLED_DEFAULT = "quadruped.urdf"
"""Newton's bundled asset used when no robot is given (ships inside the newton wheel)."""


@dataclass
class LoadedRobot:
    """A robot file loaded for planning and solving.

    Attributes:
        path: The file read.
        model: The finalized ``newton.Model`` (CPU unless a device was given).
        articulation: Its ``br.Articulation``.
    """

    path: str
    model: object
    articulation: object


def resolve_robot_path(robot: str | None) -> str:
    """A path for ``robot``: a file path, or the name of an asset bundled with Newton (default ``quadruped.urdf``)."""
    if robot is None:
        robot = BUNDLED_DEFAULT
    if os.path.isfile(robot):
        return robot
    if os.sep not in robot and "/" not in robot:
        import newton.examples

        try:
            path = newton.examples.get_asset(robot)
        except Exception:  # noqa: BLE001 - fall through to the error below
            path = None
        if path and os.path.isfile(path):
            return path
    raise ValueError(f"robot file {robot!r} not found; give a URDF/MJCF path or a Newton bundled asset such as 'quadruped.urdf'")


def load_robot(robot: str | None = None, floating: bool = False, device: str = "cpu", geometry: bool = False) -> LoadedRobot:
    """Load ``robot`` (path or bundled asset name) into a Newton model and an articulation.

    Args:
        robot: URDF (``.urdf``) or MJCF (``.xml``/``.mjcf``) path, or a bundled asset name.
        floating: Give the root a free joint where the file has none (URDF roots are fixed otherwise).
        device: Warp device for the model.
        geometry: Load visual/collision geometry (URDF); not needed for planning or IK.

    Raises:
        ValueError: For a missing, unreadable or malformed file (the parser's reason included).
        NotImplementedError: For a loop-closing joint.
    """
    import newton

    import newton_branch as br

    path = resolve_robot_path(robot)
    ext = os.path.splitext(path)[1].lower()
    if ext not in (".urdf", ".xml", ".mjcf"):
        raise ValueError(f"robot file {path!r}: unknown extension {ext!r}; expected .urdf, .xml or .mjcf")
    try:
        tree = ET.parse(path)
    except ET.ParseError as exc:
        raise ValueError(f"robot file {path!r} is not well-formed XML: {exc}") from None
    root = tree.getroot()
    expected = "robot" if ext == ".urdf" else "mujoco"
    if root.tag != expected:
        kind = "URDF" if ext == ".urdf" else "MJCF"
        raise ValueError(f"robot file {path!r}: a {kind}'s root element is <{expected}>, found <{root.tag}>")
    source = path
    if ext == ".urdf" and not geometry:
        for link in root.iter("link"):
            for tag in ("visual", "collision"):
                for el in link.findall(tag):
                    link.remove(el)
        source = ET.tostring(root, encoding="unicode")
    builder = newton.ModelBuilder()
    try:
        if ext == ".urdf":
            builder.add_urdf(source, floating=True if floating else None, collapse_fixed_joints=True)
        else:
            builder.add_mjcf(source, floating=True if floating else None, collapse_fixed_joints=True)
        model = builder.finalize(device=device)
    except Exception as exc:  # noqa: BLE001 - importer errors come in many types
        raise ValueError(f"robot file {path!r} could not be imported by Newton: {type(exc).__name__}: {exc}") from None
    if model.body_count == 0:
        raise ValueError(f"robot file {path!r} has no bodies")
    return LoadedRobot(path, model, br.Articulation.from_newton(model))
