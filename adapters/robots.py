"""The old path of robot loading, which lives in ``newton_branch.apps.robots`` (docs/decisions.md)."""

from newton_branch.apps.robots import (  # noqa: F401
    BUNDLED_DEFAULT,
    ROBOT_EXTENSIONS,
    LoadedRobot,
    RobotSource,
    load_robot,
    resolve,
    resolve_robot_path,
    robot_xml,
)
