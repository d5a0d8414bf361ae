"""The poses our IK problems read (Newton's FK of the loaded model) match yourdfpy's FK of the URDF."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from conftest import loaded


@pytest.mark.parametrize("name", ["ur10", "g1", "allegro"])
def test_newton_fk_matches_yourdfpy(name, rng):
    import newton
    import yourdfpy

    shipped = loaded(name, floating=False)  # fixed root: both tools put the root link at the origin
    model, robot = shipped.model, shipped.articulation
    urdf = yourdfpy.URDF.load(shipped.path, build_scene_graph=True, load_meshes=False)
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    q = rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0)).astype(np.float32)
    state = model.state()
    newton.eval_fk(model, wp.array(q, dtype=wp.float32, device=model.device), state.joint_qd, state)
    body_q = state.body_q.numpy()
    cfg = {}
    for b in range(robot.n_bodies):
        joint = robot.joint_names[b].rsplit("/", 1)[-1]
        if robot.dof_width[b] == 1 and joint in urdf.joint_map:
            cfg[joint] = float(q[robot.dof_start[b]])
    urdf.update_cfg(cfg)
    compared = 0
    for b in range(robot.n_bodies):
        link = robot.short_name(b)
        if link not in urdf.link_map:
            continue
        T = urdf.get_transform(link, urdf.base_link)
        np.testing.assert_allclose(body_q[b, :3], T[:3, 3], atol=1e-4, err_msg=link)
        x, y, z, w = body_q[b, 3:]
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                      [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                      [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(R, T[:3, :3], atol=1e-4, err_msg=link)
        compared += 1
    assert compared >= robot.n_bodies - 1
