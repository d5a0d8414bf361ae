# examples/quickstart_objective.py: your own IK objective in a few lines; keep the UR10's elbow up while it reaches low
import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.adapters import ik
from newton_branch.apps.robots import load_robot


@br.residual
def above(b: br.Body, height: float) -> float:
    """How far the link's origin is below ``height`` [m]; zero above it (a hinge)."""
    return wp.max(height - br.position(b, wp.vec3(0.0, 0.0, 0.0))[2], 0.0)


robot = load_robot("ur10", device="cpu")  # or device="cuda:0"
model, elbow, tool = robot.model, robot.articulation.body_index("forearm_link"), robot.articulation.body_index("wrist_3_link")
wrist = np.array([[[0.7, 0.3, 0.1]], [[0.4, -0.6, 0.2]]], np.float32)  # a target per problem: (n_problems, 1 link, 3)
elbow_up = ik.BranchObjective(above, b="forearm_link", height=0.5, weight=10.0)
for extra in ([], [elbow_up]):  # Newton's objectives from the targets, then with ours; 17 starts, 24 LM iterations
    result = ik.solve(model, ["wrist_3_link"], wrist, extra_objectives=extra)
    pose = ik.forward_kinematics(model, result.joint_q)  # (n_problems, bodies, 7)
    reach = np.linalg.norm(pose[:, tool, :3] - wrist[:, 0], axis=1)
    print(f"{'with' if extra else 'without'} the objective: elbow height {np.array2string(pose[:, elbow, 2], precision=2)} m, "
          f"wrist error {reach.max():.1e} m")
