"""The kinematic helpers over br.Body samples, evaluated in a Warp kernel on the CPU."""

from __future__ import annotations

import numpy as np
import warp as wp

import newton_branch as br


@wp.kernel
def _eval(poses: wp.array(dtype=wp.transform), twists: wp.array(dtype=wp.spatial_vector), p: wp.vec3, target: wp.quat,
          pos: wp.array(dtype=wp.vec3), rot: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    b = br.Body()
    b.pose = poses[i]
    b.value = twists[i]
    pos[i] = br.position(b, p)
    rot[i] = br.rotation_error(b, target, wp.quat_identity())


def _quat_to_matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def axis_angle_error(qa, qt):
    """Short-arc axis-angle of ``qa * qt^-1`` in float64 (quaternions xyzw)."""
    qa, qt = np.asarray(qa, np.float64), np.asarray(qt, np.float64)
    e = _quat_mul(qa, np.array([-qt[0], -qt[1], -qt[2], qt[3]]))
    if np.dot(qa, qt) < 0:
        e = -e
    n = np.linalg.norm(e[:3])
    return e[:3] * (2 * np.arctan2(n, e[3]) / n) if n > 1e-12 else 2 * e[:3]


def test_position_and_rotation_error_match_numpy():
    rng = np.random.default_rng(7)
    n = 16
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.standard_normal((n, 3))
    tw = rng.standard_normal((n, 6)) * 0.1
    p = np.array([0.1, -0.2, 0.3])
    poses = wp.array(np.concatenate([t, q], axis=1).astype(np.float32), dtype=wp.transform, device="cpu")
    twists = wp.array(tw.astype(np.float32), dtype=wp.spatial_vector, device="cpu")
    pos = wp.full(n, wp.vec3(np.nan, np.nan, np.nan), dtype=wp.vec3, device="cpu")
    rot = wp.full(n, wp.vec3(np.nan, np.nan, np.nan), dtype=wp.vec3, device="cpu")
    target = np.array([0.0, 0.0, np.sin(0.25), np.cos(0.25)])
    wp.launch(_eval, dim=n, inputs=[poses, twists, wp.vec3(*p), wp.quat(*target)], outputs=[pos, rot], device="cpu")
    for i in range(n):
        pw = _quat_to_matrix(q[i]) @ p + t[i]
        np.testing.assert_allclose(pos.numpy()[i], pw + tw[i, :3] + np.cross(tw[i, 3:], pw), rtol=1e-5, atol=1e-5)
        # axis-angle of q * target^-1 (short arc), plus the angular perturbation
        np.testing.assert_allclose(rot.numpy()[i], axis_angle_error(q[i], target) + tw[i, 3:], rtol=1e-4, atol=1e-4)


def test_tangent_struct_has_the_width():
    s = br.Tangent.struct(5)
    assert s is br.Tangent.struct(5)
    v = s()
    assert len(v.value) == 5


@wp.func
def _px(v: wp.spatial_vector, pose: wp.transform, p: wp.vec3) -> wp.float32:
    b = br.Body()
    b.pose = pose
    b.value = v
    return br.position(b, p)[1] + br.rotation_error(b, wp.quat_identity(), wp.quat_identity())[2]


@wp.kernel
def _grads(poses: wp.array(dtype=wp.transform), p: wp.vec3, dv: wp.array(dtype=wp.spatial_vector), dpose: wp.array(dtype=wp.transform),
           dp: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    v0 = wp.spatial_vector()
    pose = poses[i]
    a, b, c = wp.grad(_px)(v0, pose, p)
    dv[i] = a
    dpose[i] = b
    dp[i] = c


def test_custom_adjoints_give_the_analytic_rows_and_leave_poses_alone():
    rng = np.random.default_rng(3)
    q = rng.standard_normal((4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.standard_normal((4, 3))
    poses = wp.array(np.concatenate([t, q], axis=1).astype(np.float32), dtype=wp.transform, device="cpu")
    p = np.array([0.3, -0.1, 0.2])
    dv = wp.zeros(4, dtype=wp.spatial_vector, device="cpu")
    dpose = wp.full(4, wp.transform(wp.vec3(1.0), wp.quat(1.0, 1.0, 1.0, 1.0)), dtype=wp.transform, device="cpu")
    dp = wp.zeros(4, dtype=wp.vec3, device="cpu")
    wp.launch(_grads, dim=4, inputs=[poses, wp.vec3(*p), dv, dpose, dp], device="cpu")
    for i in range(4):
        R = _quat_to_matrix(q[i])
        pw = R @ p + t[i]
        e = np.array([0.0, 1.0, 0.0])
        # rows of y-position: [e, pw x e]; of z-rotation: [0, e_z]
        np.testing.assert_allclose(dv.numpy()[i], np.concatenate([e, np.cross(pw, e) + [0, 0, 1]]), rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(dp.numpy()[i], R.T @ e, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(dpose.numpy(), 0.0)  # the custom adjoints send nothing to the pose
