# examples/quickstart_ik.py: batched IK on the UR10 with Newton's own objectives and IKSolver's signature
import newton.ik as ik
import numpy as np
import warp as wp

from newton_branch.adapters.ik import IKSolverBranch, forward_kinematics
from newton_branch.apps.robots import load_robot

device = "cpu"  # or "cuda:0"
robot = load_robot("ur10", device=device)  # a shipped robot: robot.model is a newton.Model
model = robot.model
ee = robot.articulation.body_index("wrist_3_link")  # Newton's label is "ur10/wrist_3_link"; its last part is enough

# 4 reachable targets: the end-effector poses of random joint configurations
rng = np.random.default_rng(0)
q_goal = rng.uniform(-2.0, 2.0, (4, model.joint_coord_count)).astype(np.float32)
goal = forward_kinematics(model, q_goal)[:, ee]  # (4, 7): position [m], quaternion (x, y, z, w)

objectives = [
    ik.IKObjectivePosition(ee, wp.vec3(0.0, 0.0, 0.0), wp.array(goal[:, :3], dtype=wp.vec3, device=device)),
    ik.IKObjectiveRotation(ee, wp.quat_identity(), wp.array(goal[:, 3:], dtype=wp.vec4, device=device)),
    ik.IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper, weight=10.0),
]
# as newton.ik.IKSolver; sampler="protocol": the input pose and 16 uniform starts within the limits
solver = IKSolverBranch(model, 4, objectives, sampler="protocol", n_seeds=17, jacobian_mode=ik.IKJacobianType.ANALYTIC)
q_in = wp.array(np.tile(model.joint_q.numpy(), (4, 1)), dtype=wp.float32, device=device)
q_out = wp.zeros_like(q_in)
solver.step(q_in, q_out, iterations=24)  # the first call compiles the kernels (seconds to minutes, once)

error = np.linalg.norm(forward_kinematics(model, q_out.numpy())[:, ee, :3] - goal[:, :3], axis=1)
print(f"solved {np.sum(error < 1e-3)} of 4 problems within 1 mm; largest error {error.max() * 1e3:.1e} mm")
