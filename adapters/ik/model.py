"""Newton model helpers of the IK adapter: dof coordinates, locked joints, the reduced articulation.

Conventions: Newton's. ``joint_q`` coordinates per joint (``joint_q_start``), dofs per joint
(``joint_qd_start``); a body's joint is the one whose child it is.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

import numpy as np

import newton_branch as br

NO_LIMIT_SPAN = 9.9e5  # Newton's IKObjectiveJointLimit treats a wider range as no limit
SAMPLE_SPAN = 1.0e5  # Newton's IKSolver samples coordinates with a narrower finite range
SCALAR_JOINTS = ("prismatic", "revolute", "d6")  # one coordinate per dof


def host(a):
    return a.numpy() if hasattr(a, "numpy") else np.asarray(a)


def dof_coordinates(model) -> np.ndarray:
    """Joint coordinate read for every dof, as Newton's objectives read it: ``q_start + k`` for the
    ``k``-th dof of a joint (shape ``[joint_dof_count]``, int32)."""
    q_start, qd_start = model.joint_q_start.numpy(), model.joint_qd_start.numpy()
    dof_dim = model.joint_dof_dim.numpy()
    out = np.full(model.joint_dof_count, -1, np.int32)
    for j in range(model.joint_count):
        for k in range(int(dof_dim[j].sum())):
            out[qd_start[j] + k] = q_start[j] + k
    return out


def resolve_locked_joints(model, locked_joints) -> tuple[int, ...]:
    """Bodies (of ``br.Articulation.from_newton(model)``) whose joints are locked.

    Args:
        locked_joints: Joint names (full label or its last path component) or Newton joint indices.

    Raises:
        ValueError: Naming a joint the model does not have.
    """
    if locked_joints is None:
        return ()
    if isinstance(locked_joints, (str, int)):
        locked_joints = [locked_joints]
    full = br.Articulation.from_newton(model)
    child = model.joint_child.numpy()
    names = list(full.joint_names)
    short = {}
    for b, n in enumerate(names):
        short.setdefault(n.rsplit("/", 1)[-1], []).append(b)
    bodies = []
    for key in locked_joints:
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            if not 0 <= int(key) < model.joint_count:
                raise ValueError(f"locked joint {int(key)} does not exist: the model has joints 0..{model.joint_count - 1}")
            b = int(child[int(key)])
        elif isinstance(key, str):
            if key in names:
                b = names.index(key)
            elif len(short.get(key, ())) == 1:
                b = short[key][0]
            elif key in short:
                raise ValueError(f"locked joint {key!r} is ambiguous; use its full label ({', '.join(names[b] for b in short[key])})")
            else:
                close = difflib.get_close_matches(key, list(short) + names, n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise ValueError(f"locked joint {key!r} does not exist in this model{hint}")
        else:
            raise TypeError(f"locked joint {key!r}: give a joint name or a Newton joint index")
        bodies.append(b)
    return tuple(sorted(set(bodies)))


def locked_dof_mask(model, locked_joints) -> np.ndarray:
    """``[joint_dof_count]`` bool, ``True`` for the dofs that are optimized (Newton's ``joint_dof_mask``)."""
    full = br.Articulation.from_newton(model)
    mask = np.ones(model.joint_dof_count, bool)
    for b in resolve_locked_joints(model, locked_joints):
        mask[full.dof_start[b] : full.dof_start[b] + full.dof_width[b]] = False
    return mask


def reduced_articulation(full: br.Articulation, locked: Sequence[int]) -> tuple[br.Articulation, np.ndarray]:
    """The articulation with the joints of bodies ``locked`` made fixed (width 0), and for every dof
    of its dof vector the Newton dof it stands for (``reduced -> full``, int32)."""
    if not locked:
        return full, np.arange(full.n_dofs, dtype=np.int32)
    width = [0 if b in locked else w for b, w in enumerate(full.dof_width)]
    moving = sorted((full.dof_start[b], b) for b in range(full.n_bodies) if width[b])
    start, red_to_full, pos = [0] * full.n_bodies, [], 0
    for s, b in moving:  # keep Newton's dof order
        start[b] = pos
        red_to_full.extend(range(s, s + width[b]))
        pos += width[b]
    types = tuple("fixed" if b in locked else t for b, t in enumerate(full.joint_types))
    robot = br.Articulation(parent=full.parent, dof_width=tuple(width), body_names=full.body_names,
                            joint_names=full.joint_names, joint_types=types, dof_start=tuple(start))
    return robot, np.asarray(red_to_full, np.int32)


def joint_of(model, body: int) -> int:
    """The Newton joint whose child is ``body``."""
    child = model.joint_child.numpy()
    return int(np.flatnonzero(child == body)[0])
