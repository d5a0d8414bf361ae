"""The G1 reaches around an obstacle: both hands to targets beside a ball in front of the torso, with the
self-collision objective on the arm pairs and the world-collision objective on the arm links.

Run: ``python examples/g1_obstacle.py [--device cpu] [--batch 4]``; prints each problem's hand errors and
the smallest clearances (self and world) of the solved poses.
"""

import argparse

import numpy as np

from newton_branch.adapters import ik
from newton_branch.apps import robots

ARM = ("elbow_link", "wrist_roll_link", "wrist_pitch_link", "wrist_yaw_link")
HANDS = ["left_wrist_yaw_link", "right_wrist_yaw_link"]


def collision_objectives(model):
    """The ball in front of the G1's torso ``(x, y, z, r)`` [m] and both collision objectives: every
    left-arm link against every right-arm link, and the arm links against the ball (also
    ``bench/ik.py --collision``)."""
    pelvis = ik.forward_kinematics(model, model.joint_q.numpy()[None])[0, 0, :3]
    ball = (*(pelvis + [0.32, 0.0, 0.18]), 0.08)
    selfc = ik.IKObjectiveSelfCollision(model, [(f"left_{a}", f"right_{b}") for a in ARM for b in ARM], margin=0.02, weight=20.0)
    world = ik.IKObjectiveWorldCollision(model, [ball], margin=0.02, weight=20.0, links=[f"{s}_{a}" for s in ("left", "right") for a in ARM])
    return ball, selfc, world


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch", type=int, default=4)
    args = parser.parse_args(argv)
    model = robots.load_robot("g1", device=args.device).model
    ball, selfc, world = collision_objectives(model)
    rng = np.random.default_rng(0)
    reach = np.array(ball[:3]) + [-0.02, 0.0, 0.0] + rng.uniform(-0.03, 0.03, (args.batch, 2, 3))
    reach[:, 0, 1] += 0.16  # left hand beside the ball on its side, right hand on the other
    reach[:, 1, 1] -= 0.16
    # table-driven kernels: the plan-specialised serial module of this coupled plan (the arms are coupled
    # through the pairs) takes minutes to compile cold on a CPU
    res = ik.solve(model, HANDS, reach.astype(np.float32), solver="branch", extra_objectives=[selfc, world], order="tree",
                   schedule="serial", specialize=False)
    body_q = ik.forward_kinematics(model, res.joint_q)
    err = ik.ik_metrics(model, res.joint_q, HANDS, reach)["position_error"]
    d_self, d_world = selfc.clearances(body_q).min(axis=1), world.clearances(body_q).min(axis=1)
    for p in range(args.batch):
        print(f"problem {p}: hand errors {err[p, 0] * 1e3:6.2f} {err[p, 1] * 1e3:6.2f} mm, clearance self {d_self[p] * 1e3:6.1f} mm, "
              f"ball {d_world[p] * 1e3:6.1f} mm")
    return res, d_self, d_world, err


if __name__ == "__main__":
    main()
