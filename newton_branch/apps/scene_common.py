"""What every scene kind shares: the error type, typed key reads with the key named, the robot lookup and
``regress``'s row (``scene_files`` and ``scenes`` for IK and trajectory scenes, ``contact`` for contact scenes)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from newton_branch.apps.robots import RobotSource
from newton_branch.apps.robots import resolve as resolve_source


class SceneError(ValueError):
    """A scene or its inputs are invalid; the message names the file and the key or item."""


def resolve_robot(robot: str | None, base: Path | None = None, where: str = "arguments") -> RobotSource:
    """The robot a scene or command names, by the lookup rule of ``scene_files``' module docstring (``None`` is
    Newton's bundled ``quadruped.urdf``).

    Raises:
        SceneError: Prefixed by ``where`` (the scene file): the shipped names for an unknown name, the
            places looked at for a missing file.
    """
    try:
        return resolve_source(robot, base)
    except ValueError as exc:
        raise SceneError(f"{where}: {exc}") from None


def shipped_name(path: str) -> str | None:
    """The name of the robot of ``newton_branch.assets`` that ``path`` is, or ``None``."""
    from newton_branch import assets

    resolved = Path(path).resolve()
    return next((n for n in assets.names() if Path(assets.robot(n)).resolve() == resolved), None)


def robot_name(path: str) -> str:
    """What a robot file is called in summaries: its shipped name (``fr3``), else the file's stem
    (``quadruped``), never the full site-packages path."""
    return shipped_name(path) or Path(path).stem


def _typed(table: dict, key: str, types, where: str, what: str, default=None):
    if key not in table:
        return default
    value = table[key]
    ok = isinstance(value, types) and not (isinstance(value, bool) and bool not in _as_tuple(types))
    if not ok:
        names = " or ".join(t.__name__ for t in _as_tuple(types))
        raise SceneError(f"{where}: {what}{key} must be {names}, got {type(value).__name__} {value!r}")
    return value


def _as_tuple(types):
    return types if isinstance(types, tuple) else (types,)


def _check_keys(table: dict, allowed: Sequence[str], where: str, what: str = "") -> None:
    unknown = [k for k in table if k not in allowed]
    if unknown:
        import difflib

        hints = [f"{k!r}" + (f" (did you mean {close[0]!r}?)" if (close := difflib.get_close_matches(k, allowed, n=1)) else "")
                 for k in unknown]
        raise SceneError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(what + h for h in hints)}; "
                         f"the {'[' + what.rstrip('.') + '] table' if what else 'scene'} takes {', '.join(allowed)}")


@dataclass
class GateRow:
    """One scene of ``regress``: both runs' summaries (or the error) and the gate's verdict; ``kind``: the
    scene's (``"ik"``, ``"trajectory"``, ``"contact"``), which decides the table it is printed in."""

    scene: str
    passed: bool
    reason: str
    branch: dict | None = None
    native: dict | None = None
    kind: str = "ik"
