"""Steel's articulation size groups as BRANCH instances: the topology of each Newton articulation and the
maps from a group's instances to Newton's global bodies and dofs. Host code, no launches.

Steel groups the articulations of a model by their dof count ``s`` (``SolverSteel._size_groups``;
``_group_to_art[s][i]`` is the articulation of instance ``i``). A group is one BRANCH problem with
``B = n_s`` instances when every articulation in it has the same tree (parents, joint widths and types):
then instance ``i``'s body ``b`` is Newton's body ``body_map[i, b]`` and its dof ``d`` Newton's dof
``dof_map[i, d]``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import newton_branch as br
from newton_branch.problem.articulation import NEWTON_JOINT_TYPES


@dataclass(frozen=True)
class ArticulationTree:
    """One Newton articulation as a ``br.Articulation`` plus where its bodies and dofs live in the model.

    Attributes:
        robot: The articulation's topology (bodies in Newton's joint order, dofs in Newton's order).
        bodies: ``(n_bodies,)`` Newton body index of each local body.
        dofs: ``(n_dofs,)`` Newton dof index of each local dof (``articulation_dof_start`` onwards).
    """

    robot: br.Articulation
    bodies: np.ndarray
    dofs: np.ndarray

    @property
    def key(self) -> tuple:
        """What two articulations must share to be instances of one problem."""
        r = self.robot
        return r.parent, r.dof_width, r.joint_types


def articulation_tree(model, articulation: int) -> ArticulationTree:
    """The tree of Newton articulation ``articulation`` (its joints ``articulation_start[a] ..
    articulation_start[a + 1] - 1``, each joint's child a body).

    Raises:
        NotImplementedError: For a joint whose child already has a joint of this articulation (a
            kinematic loop), naming both joints.
        ValueError: For a joint whose parent is a body of another articulation.
    """
    start = model.articulation_start.numpy()
    first, last = int(start[articulation]), int(start[articulation + 1])
    parent = model.joint_parent.numpy()
    child = model.joint_child.numpy()
    jtype = model.joint_type.numpy()
    qd_start = model.joint_qd_start.numpy()
    labels = list(getattr(model, "joint_label", None) or [f"joint{j}" for j in range(model.joint_count)])
    body_labels = list(getattr(model, "body_label", None) or [f"body{b}" for b in range(model.body_count)])
    local = {}
    for j in range(first, last):
        c = int(child[j])
        if c in local:
            raise NotImplementedError(f"articulation {articulation}: joint {labels[j]!r} closes a kinematic loop (body "
                                      f"{body_labels[c]!r} already has joint {labels[first + local[c]]!r}); the branch "
                                      f"plans serve trees only")
        local[c] = j - first
    parents = []
    for j in range(first, last):
        p = int(parent[j])
        if p >= 0 and p not in local:
            raise ValueError(f"articulation {articulation}: joint {labels[j]!r} hangs from body {body_labels[p]!r} of another articulation")
        parents.append(-1 if p < 0 else local[p])
    dof0 = int(qd_start[first])
    robot = br.Articulation(
        parent=tuple(parents),
        dof_width=tuple(int(qd_start[j + 1] - qd_start[j]) for j in range(first, last)),
        body_names=tuple(body_labels[int(child[j])] for j in range(first, last)),
        joint_names=tuple(labels[j] for j in range(first, last)),
        joint_types=tuple(NEWTON_JOINT_TYPES.get(int(jtype[j]), f"type{int(jtype[j])}") for j in range(first, last)),
        dof_start=tuple(int(qd_start[j] - dof0) for j in range(first, last)),
    )
    return ArticulationTree(robot, np.array([int(child[j]) for j in range(first, last)], np.int32),
                            np.arange(dof0, int(qd_start[last]), dtype=np.int32))


@dataclass(frozen=True)
class SizeGroup:
    """One Steel size group as instances of one tree.

    Attributes:
        size: The group's dof count ``s``.
        articulations: ``(n_s,)`` Newton articulation of each instance (``_group_to_art[s]``).
        robot: The shared topology.
        body_map: ``(n_s, n_bodies)`` int32 Newton body per (instance, local body).
        dof_map: ``(n_s, s)`` int32 Newton dof per (instance, local dof).
    """

    size: int
    articulations: np.ndarray
    robot: br.Articulation
    body_map: np.ndarray
    dof_map: np.ndarray


def size_group(model, size: int, articulations) -> SizeGroup | str:
    """The ``SizeGroup`` of the articulations of one Steel size group, or the reason (a sentence) why
    they are not instances of one tree: a free rigid body, articulations of different trees, a loop."""
    trees = []
    for a in np.asarray(articulations, np.int64):
        try:
            trees.append(articulation_tree(model, int(a)))
        except (NotImplementedError, ValueError) as e:
            return str(e)
    if not trees:
        return "no articulations"
    first = trees[0]
    if first.robot.n_bodies == 1 and first.robot.joint_types[0] == "free":
        return "free rigid bodies (Steel's own 6x6 inverse)"
    other = next((t for t in trees if t.key != first.key), None)
    if other is not None:
        return (f"mixed size group: articulations of {size} dofs with different trees ({first.robot.n_bodies} and "
                f"{other.robot.n_bodies} bodies or other joints)")
    return SizeGroup(size, np.asarray(articulations, np.int32), first.robot, np.stack([t.bodies for t in trees]),
                     np.stack([t.dofs for t in trees]))
