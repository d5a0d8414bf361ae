"""The tree plan under ``articulated_contact_response="propagation"`` for one size group (paper Fig. 2c).

Steel's propagation plan needs, per step, each contact-touched body's 6x6 response at its centre of mass,
exact ``(A M^-1 A^T)_bb`` and mass-split (each path joint's term weighted by the number of row-bearing
bodies below it, ``_propagation_joint_split``), and, per PGS iteration, the impulse propagation
``dqd = M^-1 sum_b A_b^T p_b`` into ``v_out``. Here both come from the group's generated tree-plan solver
on the factor the dense stages already made: ``Solver.response_blocks(split=)`` for every body of the
robot, moved from the articulation origin to the body's centre of mass (``T R T^T``, ``T = [[I, -[c]x],
[0, I]]``, ``c`` Steel's ``_propagation_body_com_rel``), and one ``Solver.solve(rhs=, on=x)`` of the
impulses moved to the origin (``T^T p``). Steel refreshes the twists from ``v_out`` and runs everything else.
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def _com_shift(c: wp.vec3) -> wp.spatial_matrix:
    """``T`` with ``x_com = T x_origin`` for a body whose centre of mass is at ``c`` from the origin."""
    T = wp.identity(n=6, dtype=wp.float32)
    T[0, 4] = c[2]
    T[0, 5] = -c[1]
    T[1, 3] = -c[2]
    T[1, 5] = c[0]
    T[2, 3] = c[1]
    T[2, 4] = -c[0]
    return T


@wp.func
def _com_of(com_rel: wp.array2d(dtype=wp.float32), body: int) -> wp.vec3:
    return wp.vec3(com_rel[body, 0], com_rel[body, 1], com_rel[body, 2])


@wp.kernel
def _scatter_blocks(body_map: wp.array2d(dtype=wp.int32), com_rel: wp.array2d(dtype=wp.float32), exact: wp.array4d(dtype=wp.float32),
                    split: wp.array4d(dtype=wp.float32), exact_out: wp.array3d(dtype=wp.float32), split_out: wp.array3d(dtype=wp.float32)):
    """``dim = (n, bodies)``: ``T R T^T`` of both blocks into Steel's per-body (global) responses."""
    i, k = wp.tid()
    body = body_map[i, k]
    T = _com_shift(_com_of(com_rel, body))
    E = wp.spatial_matrix()
    S = wp.spatial_matrix()
    for r in range(6):
        for c in range(6):
            E[r, c] = exact[i, k, r, c]
            S[r, c] = split[i, k, r, c]
    E = T * E * wp.transpose(T)
    S = T * S * wp.transpose(T)
    for r in range(6):
        for c in range(6):
            exact_out[body, r, c] = E[r, c]
            split_out[body, r, c] = S[r, c]


@wp.kernel
def _split_weights(body_map: wp.array2d(dtype=wp.int32), dof_body: wp.array(dtype=wp.int32), body_to_joint: wp.array(dtype=wp.int32),
                   joint_split: wp.array(dtype=wp.int32), weights: wp.array2d(dtype=wp.float32)):
    """``dim = (n, dofs)``: each dof's weight, its joint's split count (at least 1)."""
    i, d = wp.tid()
    weights[i, d] = wp.float32(wp.max(joint_split[body_to_joint[body_map[i, dof_body[d]]]], 1))


@wp.kernel
def _origin_wrenches(body_map: wp.array2d(dtype=wp.int32), com_rel: wp.array2d(dtype=wp.float32),
                     impulses: wp.array2d(dtype=wp.float32), rhs: wp.array2d(dtype=wp.float32)):
    """``dim = (n, bodies)``: ``T^T p`` of each body's accumulated impulse, cleared after the read."""
    i, k = wp.tid()
    body = body_map[i, k]
    p = wp.spatial_vector()
    for r in range(6):
        p[r] = impulses[body, r]
        impulses[body, r] = 0.0
    w = wp.transpose(_com_shift(_com_of(com_rel, body))) * p
    for r in range(6):
        rhs[i, 6 * k + r] = w[r]


@wp.kernel
def _add_velocity(dof_map: wp.array2d(dtype=wp.int32), group_to_art: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                  z: wp.array2d(dtype=wp.float32), v_out: wp.array(dtype=wp.float32)):
    """``dim = (n, dofs)``: ``v_out += dqd = -z`` for the articulations whose dynamics are active."""
    i, d = wp.tid()
    if active[group_to_art[i]] != 0:
        v_out[dof_map[i, d]] = v_out[dof_map[i, d]] - z[i, d]


class PropagationGroup:
    """The responses and the impulse propagation of one ``InertiaGroup`` (see the module docstring)."""

    def __init__(self, group, device):
        self.group, self.device = group, device
        robot, n = group.group.robot, group.n_instances
        self.bodies = tuple(range(robot.n_bodies))
        self.dof_body = wp.array(np.array([b for b, _ in robot.dof_body], dtype=np.int32), dtype=wp.int32, device=device)
        self.exact = wp.zeros((n, robot.n_bodies, 6, 6), dtype=wp.float32, device=device)
        self.split = wp.zeros_like(self.exact)
        self.weights = wp.ones((n, robot.n_dofs), dtype=wp.float32, device=device)
        self.rhs = wp.zeros((n, 6 * robot.n_bodies), dtype=wp.float32, device=device)
        self.z = wp.zeros((n, robot.n_dofs), dtype=wp.float32, device=device)

    def responses(self, steel) -> None:
        """Exact and split responses of every body of the group into Steel's ``_propagation_body_response``
        and ``_propagation_body_response_split`` (after Steel counted this step's joint splits)."""
        g = self.group
        n, nd = g.n_instances, g.group.robot.n_dofs
        wp.launch(_split_weights, dim=(n, nd), device=self.device,
                  inputs=[g.body_map, self.dof_body, steel._body_to_joint, steel._propagation_joint_split], outputs=[self.weights])
        g.solver.response_blocks(g.x, bodies=self.bodies, out=self.exact, split=self.weights, split_out=self.split)
        wp.launch(_scatter_blocks, dim=(n, len(self.bodies)), device=self.device,
                  inputs=[g.body_map, steel._propagation_body_com_rel, self.exact, self.split],
                  outputs=[steel._propagation_body_response, steel._propagation_body_response_split])

    def propagate(self, steel) -> None:
        """The group's accumulated impulses into ``v_out`` (and cleared); Steel refreshes the twists after."""
        g = self.group
        n = g.n_instances
        wp.launch(_origin_wrenches, dim=(n, len(self.bodies)), device=self.device,
                  inputs=[g.body_map, steel._propagation_body_com_rel, steel._propagation_body_impulses, self.rhs])
        g.solver.solve(rhs=self.rhs, on=g.x).dofs(g.u, out=self.z)
        wp.launch(_add_velocity, dim=(n, g.group.robot.n_dofs), device=self.device,
                  inputs=[g.dof_map, g.group_to_art, steel._dynamics_art_active, self.z], outputs=[steel._v_out])
