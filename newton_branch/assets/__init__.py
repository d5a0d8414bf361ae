"""The paper's robots, shipped with the package (URDF/MJCF only: planning and IK need no meshes).

``ROBOTS`` is the one robot table of the project (tests, benchmarks, scenes and the command line read
it): per name the file under ``robots/``, whether the paper's robot has a free root (``floating``:
give the root a free joint where the file has none), its default end-effectors and its tangent
size. ``robot(name)`` returns the file's path. Sources, modifications and licenses:
``robots/README.md`` and the ``LICENSE`` beside each file. Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ROBOTS_DIR = Path(__file__).resolve().parent / "robots"


@dataclass(frozen=True)
class Robot:
    """One shipped robot.

    Attributes:
        name: Its name (``ur10``, ``g1``, ...).
        file: Path under ``robots/``.
        floating: The paper's robot has a free root (the file's root joint is fixed, or the MJCF has a
            ``<freejoint>`` already: then ``False`` here and the file's own joint counts).
        end_effectors: Default end-effector links for IK, or ``None`` for every leaf of the body tree.
        dofs: Tangent coordinates (Newton's ``joint_dof_count``, the free root included): the paper's sizes.
        description: One line.
    """

    name: str
    file: str
    floating: bool
    end_effectors: tuple[str, ...] | None
    dofs: int
    description: str

    @property
    def path(self) -> Path:
        return ROBOTS_DIR / self.file


_G1_EES = ("left_wrist_yaw_link", "right_wrist_yaw_link", "left_ankle_roll_link", "right_ankle_roll_link")

ROBOTS: dict[str, Robot] = {r.name: r for r in (
    Robot("ur10", "ur10/ur10.urdf", False, ("wrist_3_link",), 6, "Universal Robots UR10 arm (6 revolute joints); the tool flange"),
    Robot("fr3", "franka_fr3/fr3_franka_hand.urdf", False, ("fr3_link7",), 9,
          "Franka FR3 with its hand (7 revolute + 2 finger joints); the flange (the hand is collapsed into it)"),
    Robot("allegro", "allegro_hand/allegro_hand_description_right.urdf", False, None, 16, "Allegro right hand (16 revolute joints); the four fingertips"),
    Robot("anymal", "anymal_c/anymal.urdf", True, None, 18, "ANYbotics ANYmal C (12 revolute joints, free base); the four feet"),
    Robot("g1", "unitree_g1/g1_29dof_rev_1_0.urdf", True, _G1_EES, 35, "Unitree G1 (29 revolute joints, free pelvis); wrists and ankles"),
    Robot("g1_mjcf", "unitree_g1/g1_29dof_rev_1_0.xml", False, _G1_EES, 35, "Unitree G1 from its MJCF (29 hinges and a <freejoint>)"),
    Robot("g1_hands", "unitree_g1/g1_29dof_with_hand_rev_1_0.urdf", True, None, 49,
          "Unitree G1 with dexterous hands (43 revolute joints, free pelvis); ankles and every finger leaf"),
    Robot("g1_hands_mjcf", "unitree_g1/g1_29dof_with_hand_rev_1_0.xml", False, None, 49,
          "Unitree G1 with dexterous hands from its MJCF (43 hinges and a <freejoint>)"),
    Robot("h1", "unitree_h1_with_hand/h1_with_hand.urdf", True, None, 51,
          "Unitree H1 with hands (33 revolute joints, 12 mimic finger joints as independent dofs, free pelvis); feet and fingertips"),
)}


def names() -> tuple[str, ...]:
    """The shipped robots' names."""
    return tuple(ROBOTS)


def entry(name: str) -> Robot:
    """The table entry of a shipped robot.

    Raises:
        ValueError: For a name that is not shipped, listing the shipped names.
    """
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"no shipped robot named {name!r}; the shipped robots are {', '.join(ROBOTS)} "
                         f"(or give a URDF/MJCF file path)") from None


def robot(name: str) -> str:
    """The path of a shipped robot's file (``ur10, fr3, allegro, anymal, g1, g1_mjcf, g1_hands,
    g1_hands_mjcf, h1``).

    Raises:
        ValueError: For a name that is not shipped, listing the shipped names.
    """
    return str(entry(name).path)
