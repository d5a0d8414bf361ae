"""Writes ``quadruped_targets.npz``, the targets file of ``quadruped_file.toml``: FK of 16 random poses
of Newton's bundled quadruped (every joint uniform in +-0.6 rad about the nominal pose, seed 7) at
its four shanks, in the targets-file format of docs/scenes.md::

    python -m newton_branch.scenes.quadruped_targets
"""

from pathlib import Path

import numpy as np


def main() -> Path:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    from newton_branch.adapters import ik
    from newton_branch.apps.robots import load_robot

    loaded = load_robot("quadruped.urdf", floating=False, device="cpu")
    model, robot = loaded.model, loaded.articulation
    links = ["LF_SHANK", "RF_SHANK", "LH_SHANK", "RH_SHANK"]
    rng = np.random.default_rng(7)
    q = np.tile(model.joint_q.numpy().astype(np.float32), (16, 1))
    q += rng.uniform(-0.6, 0.6, q.shape).astype(np.float32)
    pose = ik.forward_kinematics(model, q)[:, [robot.body_index(n) for n in links]]
    out = Path(__file__).with_name("quadruped_targets.npz")
    np.savez(out, positions=pose[..., :3].astype(np.float32), rotations=pose[..., 3:].astype(np.float32), links=np.array(links))
    return out


if __name__ == "__main__":
    print(main())
