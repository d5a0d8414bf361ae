"""Sample types of residual arguments (paper Sec. III-A) and the kinematic helpers over them.

A *sample* is a Warp struct holding one block's state and a zero-initialized perturbation in its
coordinates; a residual is a function of samples and values, linear in the perturbations where it
is linearized (its rows are the derivative with respect to them).

* ``Body``: one body twist ``x_b``. ``pose`` is the body's world pose; ``value`` the twist
  perturbation ``(v, w)`` in Newton's convention (world frame, linear part at the world origin), so
  a point ``p`` of the body moves by ``v + w x p``.
* ``Dof``: one scalar joint dof: ``q`` its coordinate, ``value`` its perturbation.
* ``Tangent``: a whole block of width ``w`` (a joint tangent ``u_b`` or a free block): ``value``
  is a ``vector(w)``; ``Tangent.struct(w)`` gives the struct for a width.
"""

from __future__ import annotations

import functools

import warp as wp


@wp.struct
class Body:
    """Body sample: world ``pose`` (``wp.transform``) and twist perturbation ``value`` ``(v, w)``."""

    pose: wp.transform
    value: wp.spatial_vector


@wp.struct
class Dof:
    """Dof sample: joint coordinate ``q`` [m or rad] and its perturbation ``value``."""

    q: wp.float32
    value: wp.float32


class Tangent:
    """Marker for a block sample of any width; ``Tangent.struct(w)`` is the Warp struct of width ``w``."""

    @staticmethod
    @functools.cache
    def struct(width: int):
        vec = wp.types.vector(length=width, dtype=wp.float32)
        cls = type(f"Tangent{width}", (), {"__annotations__": {"value": vec}, "__doc__": f"Tangent sample of width {width}."})
        cls.__module__ = __name__
        return wp.struct(cls)


SAMPLE_TYPES = {Body: "twist", Dof: "dof", Tangent: "tangent"}
"""Sample type -> the kind of block slice it binds to (``"tangent"`` also accepts free blocks)."""


@wp.func
def position(b: Body, p: wp.vec3) -> wp.vec3:
    """World position of the body-frame point ``p`` [m] under the perturbation ``b.value``.

    ``transform_point(pose, p) + v + w x transform_point(pose, p)``: linear in ``b.value``; its
    rows are Newton's analytic position rows ``v + w x p_world`` per motion-subspace column.
    """
    pw = wp.transform_point(b.pose, p)
    return pw + wp.spatial_top(b.value) + wp.cross(wp.spatial_bottom(b.value), pw)


@wp.func
def rotation_error(b: Body, target: wp.quat, offset: wp.quat) -> wp.vec3:
    """Axis-angle error [rad] of the frame ``pose.q * offset`` against ``target``, perturbed by ``w``.

    Newton's rotation residual (``IKObjectiveRotation``, short arc): the axis-angle of
    ``(q * offset) * target^-1``, plus the angular perturbation ``w`` (its rows are ``w`` per
    motion-subspace column, as Newton's analytic rotation rows).
    """
    actual = wp.transform_get_rotation(b.pose) * offset
    q_err = actual * wp.quat_inverse(target)
    if wp.dot(actual, target) < 0.0:
        q_err = -q_err
    v_norm = wp.sqrt(q_err[0] * q_err[0] + q_err[1] * q_err[1] + q_err[2] * q_err[2])
    err = wp.vec3(2.0 * q_err[0], 2.0 * q_err[1], 2.0 * q_err[2])
    if v_norm > 1.0e-8:
        angle = 2.0 * wp.atan2(v_norm, q_err[3])
        err = wp.vec3(q_err[0], q_err[1], q_err[2]) * (angle / v_norm)
    return err + wp.spatial_bottom(b.value)


# Custom adjoints: the analytic rows with respect to the perturbation, so autodiff of a residual that
# is linear in the perturbation yields exactly Newton's hand-written rows without differentiating
# the pose arithmetic. Poses are state, not variables: no adjoint flows into them.


@wp.func_grad(position)
def _position_grad(b: Body, p: wp.vec3, adj_ret: wp.vec3):
    pw = wp.transform_point(b.pose, p)
    # d/dv = I, d/dw (w x pw) = -[pw]x, so adj_w = [pw]x adj = pw x adj
    wp.adjoint[b.value] += wp.spatial_vector(adj_ret, wp.cross(pw, adj_ret))
    # d/dp = (I + [w]x) R: adj_p = R^T (adj - w x adj)
    w = wp.spatial_bottom(b.value)
    wp.adjoint[p] += wp.quat_rotate_inv(wp.transform_get_rotation(b.pose), adj_ret - wp.cross(w, adj_ret))


@wp.func_grad(rotation_error)
def _rotation_error_grad(b: Body, target: wp.quat, offset: wp.quat, adj_ret: wp.vec3):
    wp.adjoint[b.value] += wp.spatial_vector(wp.vec3(0.0), adj_ret)


# Samples as differentiable functions of the state (``codegen.evaluate``): a sample built at a detached
# copy of its state, with the perturbation that takes the copy to the state, has the state's value and,
# through the residual's rows, the state's derivative. Autodiff through forward kinematics (Newton's
# autodiff IK) then sees exactly the rows the solver linearizes.


@wp.func
def detached_pose(t: wp.transform) -> wp.transform:
    """``t``, through which no adjoint flows."""
    return t


@wp.func_grad(detached_pose)
def _detached_pose_grad(t: wp.transform, adj_ret: wp.transform):
    wp.adjoint[t] += wp.transform(wp.vec3(0.0), wp.quat(0.0, 0.0, 0.0, 0.0))


@wp.func
def detached_scalar(x: wp.float32) -> wp.float32:
    """``x``, through which no adjoint flows."""
    return x


@wp.func_grad(detached_scalar)
def _detached_scalar_grad(x: wp.float32, adj_ret: wp.float32):
    wp.adjoint[x] += 0.0


@wp.func
def twist_delta(p0: wp.transform, p: wp.transform) -> wp.spatial_vector:
    """The twist ``(v, w)`` (``Body.value``'s convention) that moves pose ``p0`` to ``p`` to first order.

    ``w = 2 vec(q q0^-1)``, ``v = t - t0 - w x t0``: exactly zero at ``p = p0``, and its derivative
    there is the map from pose perturbations to twists.
    """
    q = wp.transform_get_rotation(p) * wp.quat_inverse(wp.transform_get_rotation(p0))
    w = wp.vec3(2.0 * q[0], 2.0 * q[1], 2.0 * q[2])
    t0 = wp.transform_get_translation(p0)
    return wp.spatial_vector(wp.transform_get_translation(p) - t0 - wp.cross(w, t0), w)
