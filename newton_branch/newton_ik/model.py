"""Newton model helpers of the IK adapter and the trajectory baseline: dof coordinates, locked joints, Newton's
``joint_dof_mask``, the reduced articulation, Newton's forward kinematics of a batch (``forward_kinematics``).

Conventions: Newton's. ``joint_q`` coordinates per joint (``joint_q_start``), dofs per joint
(``joint_qd_start``); a body's joint is the one whose child it is.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence

import numpy as np
import warp as wp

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


def link_bodies(articulation: br.Articulation, links, what: str = "link") -> list[int]:
    """Body indices of ``links`` (names or indices) in ``articulation``.

    Raises:
        ValueError: ``"<what> '<link>': ..."`` for the first link the articulation lacks.
    """
    bodies = []
    for link in links:
        try:
            bodies.append(articulation.body_index(link))
        except (ValueError, IndexError, TypeError) as exc:
            raise ValueError(f"{what} {link!r}: {exc}") from None
    return bodies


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


QUATERNION_JOINTS = ("ball", "free", "distance")  # integrated through a quaternion: masked all or nothing


def check_joint_dof_mask(model, joint_dof_mask, who: str) -> np.ndarray | None:
    """The host copy of a Newton ``joint_dof_mask`` (bool ``[joint_dof_count]``, ``True`` = optimized,
    ``False`` = held: an exactly-zero update), checked as Newton 1.8's ``IKOptimizerLM`` checks it, with
    its exception and exact message, so code and tests written for Newton see the same error; a note on
    the exception (``newton_error``), prefixed by ``who``, says what was given and what to do. ``None``
    for no mask.

    Raises:
        ValueError: ``"joint_dof_mask must have dtype wp.bool"``, ``"... must have shape [joint_dof_count]"``, ``"... must be on the model device"``, or
            ``"joint_dof_mask partially masks joint J (FREE): ..."`` for a free / ball / distance joint
            masked partially (its rotation is a quaternion); the note names the joint and its dofs. Anything
            but a ``wp.array`` (which Newton does not check) is refused with the adapter's own message.
    """
    from ._newton import JointType, newton_error

    if joint_dof_mask is None:
        return None
    n = model.joint_dof_count
    if not isinstance(joint_dof_mask, wp.array):  # Newton does not check this (it fails later, e.g. on .numpy())
        raise ValueError(f"{who}: joint_dof_mask must be a wp.array of dtype wp.bool and shape [joint_dof_count] = [{n}] "
                         f"(True = optimized), got {type(joint_dof_mask).__name__}")
    if joint_dof_mask.dtype != wp.bool:
        raise newton_error("joint_dof_mask must have dtype wp.bool",
                           f"{who}: joint_dof_mask has dtype {getattr(joint_dof_mask.dtype, '__name__', joint_dof_mask.dtype)}; "
                           f"it must be wp.bool (True = optimized, Newton's convention)")
    if joint_dof_mask.ndim != 1 or joint_dof_mask.shape[0] != n:
        raise newton_error("joint_dof_mask must have shape [joint_dof_count]",
                           f"{who}: joint_dof_mask has shape {tuple(joint_dof_mask.shape)}; it must be [joint_dof_count] = [{n}] "
                           f"(one entry per dof, in Newton's joint_qd order)")
    if joint_dof_mask.device != model.device:
        raise newton_error("joint_dof_mask must be on the model device",
                           f"{who}: joint_dof_mask is on {joint_dof_mask.device}; it must be on the model's device {model.device}")
    mask = np.asarray(joint_dof_mask.numpy(), bool).copy()
    full = br.Articulation.from_newton(model)
    for b in range(full.n_bodies):
        s, w = full.dof_start[b], full.dof_width[b]
        part = mask[s : s + w]
        if w and full.joint_types[b] in QUATERNION_JOINTS and part.any() and not part.all():
            held = [s + k for k in range(w) if not part[k]]
            j = joint_of(model, b)
            kind = JointType(int(model.joint_type.numpy()[j])).name
            raise newton_error(
                f"joint_dof_mask partially masks joint {j} ({kind}): quaternion-integrated joints must have all of their DOFs "
                f"masked together",
                f"{who}: joint_dof_mask holds dofs {held} of joint {full.joint_names[b]!r} ({full.joint_types[b]}) but not its "
                f"other dofs: a free, ball or distance joint is masked all or nothing (its rotation is a quaternion); set all "
                f"of its dofs {s}..{s + w - 1} to False, or none")
    return mask


def held_dofs(model, locked_bodies: Sequence[int] = (), mask: np.ndarray | None = None) -> np.ndarray:
    """``[joint_dof_count]`` bool, ``True`` for the dofs held out of the solve: those of the joints of
    ``locked_bodies`` and those ``mask`` (a checked ``joint_dof_mask``, ``True`` = optimized) holds."""
    full = br.Articulation.from_newton(model)
    held = np.zeros(model.joint_dof_count, bool) if mask is None else ~np.asarray(mask, bool)
    for b in locked_bodies:
        held[full.dof_start[b] : full.dof_start[b] + full.dof_width[b]] = True
    return held


def reduced_articulation(full: br.Articulation, locked: Sequence[int], held: np.ndarray | None = None) -> tuple[br.Articulation, np.ndarray]:
    """The articulation without the held dofs: the joints of bodies ``locked`` made fixed (width 0),
    and, with ``held`` (``[n_dofs]`` bool, ``True`` = held), every held dof removed (a joint all of whose
    dofs are held becomes fixed; a D6 joint keeps its other axes). Also, for every dof of its dof
    vector, the Newton dof it stands for (``reduced -> full``, int32, in Newton's dof order)."""
    held = np.zeros(full.n_dofs, bool) if held is None else np.asarray(held, bool).copy()
    for b in locked:
        held[full.dof_start[b] : full.dof_start[b] + full.dof_width[b]] = True
    if not held.any():
        return full, np.arange(full.n_dofs, dtype=np.int32)
    kept = [[full.dof_start[b] + k for k in range(full.dof_width[b]) if not held[full.dof_start[b] + k]] for b in range(full.n_bodies)]
    width = [len(k) for k in kept]
    moving = sorted((full.dof_start[b], b) for b in range(full.n_bodies) if width[b])
    start, red_to_full, pos = [0] * full.n_bodies, [], 0
    for _, b in moving:  # keep Newton's dof order
        start[b] = pos
        red_to_full.extend(kept[b])
        pos += width[b]
    types = tuple("fixed" if full.dof_width[b] and not width[b] else t for b, t in enumerate(full.joint_types))
    robot = br.Articulation(parent=full.parent, dof_width=tuple(width), body_names=full.body_names,
                            joint_names=full.joint_names, joint_types=types, dof_start=tuple(start))
    return robot, np.asarray(red_to_full, np.int32)


def joint_of(model, body: int) -> int:
    """The Newton joint whose child is ``body``."""
    child = model.joint_child.numpy()
    return int(np.flatnonzero(child == body)[0])


def forward_kinematics(model, joint_q) -> np.ndarray:
    """Newton's FK of ``joint_q`` ``(n, n_coords)``: body poses ``(n, n_bodies, 7)`` (numpy)."""
    q = wp.array(np.ascontiguousarray(joint_q, dtype=np.float32), dtype=wp.float32, device=model.device)
    n = q.shape[0]
    body_q = wp.zeros((n, model.body_count), dtype=wp.transform, device=model.device)
    body_qd = wp.zeros((n, model.body_count), dtype=wp.spatial_vector, device=model.device)
    qd = wp.zeros((n, model.joint_dof_count), dtype=wp.float32, device=model.device)
    from ._newton import eval_fk_batched

    eval_fk_batched(model, q, qd, body_q, body_qd)
    return body_q.numpy().copy()
