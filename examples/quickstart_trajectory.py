# examples/quickstart_trajectory.py: trajectory IK on the UR10, 2 trajectories of 12 frames at 30 Hz
import newton.ik as ik
import numpy as np
import warp as wp

from newton_branch.adapters import trajectory as tj
from newton_branch.adapters.ik import forward_kinematics
from newton_branch.apps.robots import load_robot

device = "cpu"  # or "cuda:0"
robot = load_robot("ur10", device=device)
model = robot.model
ee = robot.articulation.body_index("wrist_3_link")
n_problems, n_frames = 2, 12  # rows p * n_frames + t

# targets: the end-effector poses along a straight joint-space path from the nominal pose to a random one
rng = np.random.default_rng(0)
q0 = model.joint_q.numpy()
q1 = q0 + rng.uniform(-0.5, 0.5, (n_problems, q0.size))
f = np.linspace(0.0, 1.0, n_frames)[None, :, None]
path = ((1.0 - f) * q0 + f * q1[:, None]).reshape(n_problems * n_frames, -1).astype(np.float32)
goal = forward_kinematics(model, path)[:, ee]

objectives = [  # Newton's per-frame objectives, targets sized n_problems * n_frames, and the trajectory terms
    ik.IKObjectivePosition(ee, wp.vec3(0.0, 0.0, 0.0), wp.array(goal[:, :3], dtype=wp.vec3, device=device)),
    ik.IKObjectiveRotation(ee, wp.quat_identity(), wp.array(goal[:, 3:], dtype=wp.vec4, device=device), weight=0.5),
    ik.IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper, weight=10.0),
    tj.IKObjectiveSmoothness(model, derivative=1, dt=1 / 30, weight=0.005),  # joint velocity
    tj.IKObjectiveSmoothness(model, derivative=2, dt=1 / 30, weight=0.0005),  # joint acceleration
    tj.IKObjectiveJointReference(model, q0, weight=1e-3),
]
solver = tj.TrajectoryIKBranch(model, n_frames, objectives, n_problems, time="cyclic", schedule="fused")
q = wp.array(np.tile(q0, (n_problems * n_frames, 1)), dtype=wp.float32, device=device)  # frame 0 is held (fixed_frames=(0,))
solver.step(q, q, iterations=32)

error = np.linalg.norm(forward_kinematics(model, q.numpy())[:, ee, :3] - goal[:, :3], axis=1)
print(f"cost per trajectory: {np.array2string(solver.compute_costs(q).numpy(), precision=4)}")
print(f"tracking error: median {np.median(error) * 1e3:.2f} mm, max {error.max() * 1e3:.2f} mm (smoothness trades some tracking)")
