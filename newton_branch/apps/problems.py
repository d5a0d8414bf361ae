"""The paper's IK problems, stated with the public API (Sec. IV-a, V-A).

Single-frame IK: position and rotation residuals on end-effector bodies, joint-limit residuals on
every limited dof, and damping ``lambda I`` on the tangents. Trajectory IK adds a frame axis and a
velocity smoothness residual coupling neighbouring frames of every dof.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

import newton_branch as br

LIMITED_JOINTS = ("revolute", "prismatic", "d6")


@br.residual
def reach(b: br.Body, target: wp.vec3, offset: wp.vec3) -> wp.vec3:
    """Position error [m] of the body point ``offset`` against ``target`` (world)."""
    return br.position(b, offset) - target


@br.residual
def orient(b: br.Body, target: wp.quat, offset: wp.quat) -> wp.vec3:
    """Rotation error [rad] of the body frame (times ``offset``) against ``target``."""
    return br.rotation_error(b, target, offset)


@br.residual
def limit(d: br.Dof, lo: float, hi: float) -> float:
    """Violation of the joint limits ``[lo, hi]``."""
    v = d.q + d.value
    return wp.max(v - hi, 0.0) + wp.max(lo - v, 0.0)


@br.residual
def smooth(a: br.Dof, b: br.Dof, inv_dt: float) -> float:
    """Finite-difference joint velocity between neighbouring frames [rad/s or m/s]."""
    return ((b.q + b.value) - (a.q + a.value)) * inv_dt


@dataclass
class IKProblem:
    """An IK problem and its blocks.

    Attributes:
        problem: The ``br.Problem``.
        u: Joint tangents, ``B`` instances (and ``T`` frames).
        x: Body twists.
        end_effectors: Body indices carrying reach and orient residuals.
    """

    problem: br.Problem
    u: object
    x: object
    end_effectors: tuple


def default_end_effectors(robot: br.Articulation) -> tuple[int, ...]:
    """The leaves of the body tree (hands, feet, tool flanges)."""
    return tuple(b for b in range(robot.n_bodies) if not robot.children[b])


def ik_problem(
    robot: br.Articulation,
    instances: int = 1,
    frames: int | None = None,
    end_effectors=None,
    limits=None,
    damping: float = 1e-3,
    smoothness_weight: float = 0.05,
    frame_rate: float = 30.0,
) -> IKProblem:
    """Build single-frame IK (``frames=None``) or trajectory IK (``frames=T``) on ``robot``.

    Args:
        robot: The articulation.
        instances: Batch size ``B``.
        frames: Horizon ``T`` for trajectory IK (needs ``T >= 2``), or ``None``.
        end_effectors: Body indices or names with reach/orient residuals (default: tree leaves).
        limits: ``(lower, upper)`` per dof of the dof vector, or ``None`` for +-pi (values only
            matter to a solver, not to the plan).
        damping: ``lambda`` of the damping term.
        smoothness_weight: Weight of the velocity residual (trajectory IK).
        frame_rate: Frames per second [Hz] of the velocity residual.
    """
    if frames is not None and frames < 2:
        raise ValueError(f"trajectory IK needs frames >= 2, got {frames}; use frames=None for single-frame IK")
    u = br.tangents(robot, instances=instances, frames=frames)
    x = br.twists(u)
    ees = default_end_effectors(robot) if end_effectors is None else tuple(robot.body_index(e) for e in end_effectors)
    if not ees:
        raise ValueError("no end-effector bodies")
    prob = br.Problem()
    lead = (instances,) + ((frames,) if frames else ()) + (len(ees),)
    identity = np.zeros(lead + (4,), np.float32)
    identity[..., 3] = 1.0
    prob.add(reach, b=x[list(ees)], target=np.zeros(lead + (3,), np.float32), offset=(0.0, 0.0, 0.0), name="reach")
    prob.add(orient, b=x[list(ees)], target=identity, offset=(0.0, 0.0, 0.0, 1.0), name="orient")
    limited = [s + j for b, (s, d) in enumerate(zip(robot.dof_start, robot.dof_width))
               if robot.joint_types[b] in LIMITED_JOINTS for j in range(d)]
    if limited:
        lo, hi = (np.full(robot.n_dofs, -np.pi, np.float32), np.full(robot.n_dofs, np.pi, np.float32)) if limits is None else limits
        lo = np.asarray(lo, np.float32)[limited]
        hi = np.asarray(hi, np.float32)[limited]
        prob.add(limit, d=u.dofs[limited], lo=lo, hi=hi, weight=10.0, name="limit")
    prob.add(br.damping(u, weight=damping), name="damping")
    if frames:
        prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=float(frame_rate), weight=smoothness_weight, name="smooth")
    return IKProblem(prob, u, x, ees)
