# examples/quickstart_contact.py: Newton's SolverSteel with generated contact-response kernels, ANYmal-C standing
import numpy as np

from newton_branch.adapters.contact import SolverSteelBranch
from newton_branch.apps import worlds

scene = worlds.standing_worlds("anymal", 2, device="cpu")  # 2 worlds, drives holding the pose; or device="cuda:0"
solver = SolverSteelBranch(scene.model, articulation_constraint_max=64, order="dense", schedule="levels")  # SolverSteel's keywords
print("articulation sizes replaced:", solver.replaced, "- left to Steel:", solver.native_groups)

(state, next_state), control, pipeline, contacts = scene.substep_buffers()
for _ in range(5):  # 5 substeps of 5 ms; the first compiles the collision and solver kernels
    pipeline.collide(state, contacts)
    solver.step(state, next_state, control, contacts, 0.005)
    state, next_state = next_state, state
print(f"after 5 substeps the largest joint speed is {np.abs(state.joint_qd.numpy()).max():.2f} (rad/s or m/s)")
