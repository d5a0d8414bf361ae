"""``IKSetup``: an IK problem's set-up (objectives, Newton's ``joint_dof_mask``, locked joints) validated
once, frozen, and handed from ``IKSolverBranch`` down to its ``IKOptimizerBranch``."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

import newton_branch as br
from newton_branch.newton_ik.model import check_joint_dof_mask, held_dofs, reduced_articulation, resolve_locked_joints
from newton_branch.newton_ik.objectives import validate_objectives


def _frozen(a: np.ndarray | None) -> np.ndarray | None:
    if a is not None:
        a.flags.writeable = False
    return a


@dataclass(frozen=True)
class IKSetup:
    """The checked set-up of one IK problem; it iterates as its objectives, so it may stand where
    ``IKOptimizerLM`` takes them (``IKOptimizerBranch`` then checks nothing again).

    Attributes:
        model: The ``newton.Model``; objectives: the objectives, checked (``validate_objectives``).
        joint_dof_mask: Newton's mask as given (``wp.array`` of ``wp.bool``, ``[joint_dof_count]``) or ``None``;
            mask: its host copy (``True`` = optimized).
        held: ``[joint_dof_count]`` bool, the dofs held out of the solve (mask and ``locked_joints``).
        full, robot: The model's articulation and the reduced one (held dofs removed).
        solved_dofs: ``[robot.n_dofs]`` int32, the Newton dof of each solved dof; locked_bodies: bodies
            whose joints are held whole.
    """

    model: object
    objectives: tuple
    joint_dof_mask: object
    mask: np.ndarray | None
    held: np.ndarray
    full: br.Articulation
    robot: br.Articulation
    solved_dofs: np.ndarray
    locked_bodies: tuple[int, ...]

    @classmethod
    def build(cls, model, objectives, joint_dof_mask=None, locked_joints=None, who: str = "IKOptimizerBranch") -> IKSetup:
        """Check ``objectives``, ``joint_dof_mask`` and ``locked_joints`` in that order (``who`` prefixes the notes).

        Raises:
            ValueError: As ``validate_objectives``, ``check_joint_dof_mask``, ``resolve_locked_joints``; every dof held.
            TypeError: An objective type without a term, or a locked joint that is neither a name nor an index.
        """
        objectives = tuple(objectives)
        validate_objectives(model, objectives)
        mask = check_joint_dof_mask(model, joint_dof_mask, who)
        locked = resolve_locked_joints(model, locked_joints)
        full = br.Articulation.from_newton(model)
        held = held_dofs(model, locked, mask)
        robot, solved = reduced_articulation(full, (), held)
        if robot.n_dofs == 0:
            raise ValueError("IKOptimizerBranch: every dof is held (locked_joints, joint_dof_mask); nothing to solve")
        locked_bodies = tuple(b for b in range(full.n_bodies) if full.dof_width[b] and robot.dof_width[b] == 0)
        return cls(model, objectives, joint_dof_mask, _frozen(mask), _frozen(held), full, robot, _frozen(solved), locked_bodies)

    def __iter__(self) -> Iterator:
        return iter(self.objectives)

    def __len__(self) -> int:
        return len(self.objectives)

    def __getitem__(self, k):
        return self.objectives[k]
