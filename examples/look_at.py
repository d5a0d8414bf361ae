"""A user-defined IK objective in a few lines: point a link's axis at a target (UR10's tool looks at a point).

Run: ``python examples/look_at.py [--device cpu] [--batch 4]``
"""

import argparse

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.adapters import ik
from newton_branch.apps import robots


@br.residual
def look_at(b: br.Body, axis: wp.vec3, target: wp.vec3) -> wp.vec3:
    """The body-frame unit ``axis`` [world direction] minus the unit direction from the body to ``target``."""
    origin = br.position(b, wp.vec3(0.0))
    return (br.position(b, axis) - origin) - wp.normalize(target - origin)


class IKObjectiveLookAt(ik.BranchObjective):
    """Link ``link``'s ``axis`` points at ``targets`` ``(n_problems, 3)`` [m]."""

    residual = look_at

    def __init__(self, link, axis, targets, weight=1.0):
        super().__init__(b=link, axis=axis, target=targets, weight=weight)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch", type=int, default=4)
    args = parser.parse_args(argv)
    model = robots.load_robot("ur10", device=args.device).model
    rng = np.random.default_rng(0)
    targets = rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.0], (args.batch, 3)).astype(np.float32)
    look = IKObjectiveLookAt("wrist_3_link", (0.0, 1.0, 0.0), wp.array(targets, dtype=wp.vec3, device=args.device))
    res = ik.solve(model, "wrist_3_link", np.tile([[[0.6, 0.2, 0.5]]], (args.batch, 1, 1)), extra_objectives=[look], solver="branch")
    print(f"cost per problem: {np.array2string(res.costs, precision=6)}")
    return res


if __name__ == "__main__":
    main()
