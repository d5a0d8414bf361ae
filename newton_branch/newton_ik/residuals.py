"""Newton's IK objectives as residual terms, in Newton's conventions (signs, weights, one-sided limit rows).

Each definition is one ``wp.func`` used twice: by the ``@br.residual`` term the solver linearizes and
by the optimizer's own residual evaluation (Newton's residual vector, its costs), so the two cannot
drift apart. All are affine in the sample's perturbation, so evaluating them at a step gives the
linearized residual ``r + J dz``.
"""

from __future__ import annotations

import warp as wp

import newton_branch as br


@wp.func
def position_error(b: br.Body, target: wp.vec3, offset: wp.vec3) -> wp.vec3:
    """Newton's ``IKObjectivePosition`` residual [m], unweighted: ``target - p`` for the body point ``offset``."""
    return target - br.position(b, offset)


@br.residual
def reach_newton(b: br.Body, target: wp.vec3, offset: wp.vec3) -> wp.vec3:
    """``position_error``: ``reach`` with Newton's sign (``target - p``), so residual vectors equal Newton's."""
    return position_error(b, target, offset)


@wp.func
def limit_violation(q: float, value: float, lo: float, hi: float) -> float:
    """Newton's ``IKObjectiveJointLimit`` residual linearized at ``q``, unweighted.

    The violation ``max(0, q - hi) + max(0, lo - q)`` at ``q`` plus Newton's analytic one-sided slope
    (``+1`` where ``q >= hi``, ``-1`` where ``q <= lo``, else 0) times the perturbation ``value``.
    """
    slope = wp.float32(0.0)
    if q >= hi:
        slope = 1.0
    elif q <= lo:
        slope = -1.0
    return wp.max(0.0, q - hi) + wp.max(0.0, lo - q) + slope * value


@br.residual
def limit_newton(d: br.Dof, lo: float, hi: float) -> float:
    """``limit_violation``: the joint-limit residual with Newton's rows (``limit`` differs at the bounds)."""
    return limit_violation(d.q, d.value, lo, hi)


@wp.func
def posture_error(q: float, value: float, rest: float) -> float:
    """Posture (rest-pose) residual [m or rad], unweighted: ``q + value - rest``."""
    return q + value - rest


@br.residual
def posture(d: br.Dof, rest: float) -> float:
    """``posture_error``: pulls a dof toward its rest coordinate (weight: per-dof posture weight)."""
    return posture_error(d.q, d.value, rest)


@br.residual
def rotation_newton(b: br.Body, target: wp.quat, offset: wp.quat) -> wp.vec3:
    """Newton's ``IKObjectiveRotation`` residual [rad]: ``br.rotation_error`` of the body frame (times ``offset``)."""
    return br.rotation_error(b, target, offset)
