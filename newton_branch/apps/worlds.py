"""Contact worlds for SolverSteel: a robot standing on a ground plane (drives holding its nominal pose),
optionally with free boxes, replicated to ``worlds`` copies. Used by the tests and the contact scenes.

A robot is a shipped name (``newton_branch.assets``) or a Newton bundled asset such as
``"quadruped.urdf"`` (``apps.robots.resolve``); its collision shapes are the file's primitives. It
is placed so that the lowest point of its collision shapes (a bounding-sphere bound, so slightly below
the true lowest point) lies ``sink`` below the ground: the feet press into it and the first substep
already has contact impulses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DRIVE_KE, DRIVE_KD = 150.0, 5.0  # [N m / rad], [N m s / rad]: position drives holding the nominal pose


@dataclass(frozen=True)
class ContactWorlds:
    """A finalized model of ``worlds`` copies and its starting state.

    Attributes:
        model: ``newton.Model``.
        state: ``newton.State`` at the nominal pose (``eval_fk``), zero velocities.
        worlds: Copies of the robot (one articulation each).
        robot: The robot name it was built from.
        boxes: Free boxes per world.
    """

    model: object
    state: object
    worlds: int
    robot: str
    boxes: int

    def substep_buffers(self, states: int = 2, deterministic: bool = False):
        """What stepping these worlds takes: ``(states, control, pipeline, contacts)``, ``states`` fresh
        ``newton.State``s (the first at the start), a control, a ``newton.CollisionPipeline`` and its contacts.
        ``deterministic``: the pipeline sorts its contacts (``CollisionPipeline(deterministic=True)``), so that
        two runs hold the same contacts in the same order on CUDA (and so, under Steel's
        ``deterministic=RUN_TO_RUN``, the same rows in the same slots)."""
        import newton

        out = [self.model.state() for _ in range(states)]
        out[0].assign(self.state)
        pipeline = newton.CollisionPipeline(self.model, deterministic=deterministic)
        return out, self.model.control(), pipeline, pipeline.contacts()


def _lowest_point(builder, device) -> float:
    """Lowest z over the collision shapes of a single-robot builder at its nominal pose (bounding spheres),
    its model finalized on ``device`` (the one the worlds run on: no hidden CPU model, no CPU compile)."""
    import newton
    import warp as wp

    model = builder.finalize(device=device)

    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    body_q = state.body_q.numpy()
    shape_body = model.shape_body.numpy()
    shape_X = model.shape_transform.numpy()
    scale = model.shape_scale.numpy()
    lowest = np.inf
    for s, b in enumerate(shape_body):
        if b < 0:
            continue
        X = wp.transform_multiply(wp.transform(*body_q[b]), wp.transform(*shape_X[s]))
        lowest = min(lowest, float(wp.transform_get_translation(X)[2]) - float(np.linalg.norm(scale[s])))
    return lowest


def standing_worlds(robot: str, worlds: int, *, boxes: int = 0, sink: float = 0.005, floating: bool = True,
                    device="cpu") -> ContactWorlds:
    """``worlds`` copies of ``robot`` standing on one ground plane (``floating``: a free root, else the
    root fixed where the file puts it, e.g. an arm on its base), each with ``boxes`` free 0.1 m cubes
    resting beside it.

    Raises:
        ValueError: For ``worlds < 1`` or ``boxes < 0``, or a robot that cannot be loaded.
    """
    import newton
    import warp as wp

    from newton_branch.apps.robots import add_robot, resolve, robot_xml

    if isinstance(worlds, bool) or not isinstance(worlds, (int, np.integer)) or worlds < 1:
        raise ValueError(f"standing_worlds: worlds={worlds!r}; give at least 1 world (the batch B)")
    if isinstance(boxes, bool) or not isinstance(boxes, (int, np.integer)) or boxes < 0:
        raise ValueError(f"standing_worlds: boxes={boxes!r}; give a count >= 0")
    source = resolve(robot)
    _, mjcf = robot_xml(source.path, True)

    def robot_builder(z: float):
        b = newton.ModelBuilder()
        add_robot(b, source.path, mjcf, xform=wp.transform((0.0, 0.0, z), wp.quat_identity()), floating=floating,
                  collapse_fixed_joints=True, enable_self_collisions=False)  # one MissingMeshWarning, not one per mesh
        for i in range(len(b.joint_target_ke)):
            b.joint_target_ke[i], b.joint_target_kd[i] = DRIVE_KE, DRIVE_KD
        return b

    z = -_lowest_point(robot_builder(0.0), device) - sink if floating else 0.0
    sub = robot_builder(z)
    for k in range(boxes):
        body = sub.add_body(xform=wp.transform((0.8, 0.3 * k, 0.1 - sink), wp.quat_identity()))
        sub.add_shape_box(body, hx=0.1, hy=0.1, hz=0.1)
    root = newton.ModelBuilder()
    root.replicate(sub, int(worlds))
    root.add_ground_plane()
    model = root.finalize(device=device)
    state = model.state()
    newton.eval_fk(model, model.joint_q, model.joint_qd, state)
    return ContactWorlds(model, state, int(worlds), robot, int(boxes))
