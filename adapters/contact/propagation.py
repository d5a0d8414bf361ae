"""The tree plan under ``articulated_contact_response="propagation"`` for one size group (paper Fig. 2c).

Steel's propagation plan needs, per step, each contact-touched body's 6x6 response at its centre of mass,
exact ``(A M^-1 A^T)_bb`` and mass-split (each path joint's term weighted by the number of row-bearing
bodies below it, ``_propagation_joint_split``), and, per PGS iteration, the impulse propagation
``dqd = M^-1 sum_b A_b^T p_b`` into ``v_out``. Here both come from the group's generated tree-plan solver
on the factor the dense stages already made: ``Solver.response_blocks(split=)`` for the bodies that carry
this step's propagation rows (device slots read from the rows themselves: Steel keeps its own active-body list,
``_propagation_body_list``, only where its CPU, colored or cached kernels need it, never on CUDA's tiled tree
kernels; the sweeps skip the other bodies), moved from the articulation origin to the body's centre
of mass (``T R T^T``, ``T = [[I, -[c]x], [0, I]]``, ``c`` Steel's ``_propagation_body_com_rel``), and one
``Solver.solve(rhs=, on=x)`` of the impulses moved to the origin (``T^T p``). Steel refreshes the twists.
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def _com_shift(c: wp.vec3) -> wp.spatial_matrix:
    """``T`` with ``x_com = T x_origin`` for a body whose centre of mass is at ``c`` from the origin."""
    T = wp.identity(n=6, dtype=wp.float32)
    K = wp.skew(c)  # [c]x
    for r in range(3):
        for k in range(3):
            T[r, 3 + k] = -K[r, k]
    return T


@wp.func
def _com_of(com_rel: wp.array2d(dtype=wp.float32), body: int) -> wp.vec3:
    return wp.vec3(com_rel[body, 0], com_rel[body, 1], com_rel[body, 2])


@wp.kernel
def _active_slots(group_to_art: wp.array(dtype=wp.int32), art_to_world: wp.array(dtype=wp.int32), row_count: wp.array(dtype=wp.int32),
                  body_a: wp.array2d(dtype=wp.int32), body_b: wp.array2d(dtype=wp.int32), body_to_articulation: wp.array(dtype=wp.int32),
                  local_of: wp.array(dtype=wp.int32), seen: wp.array2d(dtype=wp.int32), slots: wp.array2d(dtype=wp.int32),
                  count: wp.array(dtype=wp.int32)):
    """``dim = n``: the instance's bodies that carry a propagation row of its world (the rows below Steel's
    ``_propagation_constraint_count``, either side), as local body indices in ascending order in slots
    ``0 .. count[i] - 1`` (``seen``: ``(n, bodies)`` scratch, left cleared)."""
    i = wp.tid()
    art = group_to_art[i]
    world = art_to_world[art]
    for r in range(wp.min(row_count[world], body_a.shape[1])):
        for side in range(2):
            b = body_a[world, r]
            if side == 1:
                b = body_b[world, r]
            if b >= 0:
                if body_to_articulation[b] == art:
                    seen[i, local_of[b]] = 1
    k = int(0)
    for local in range(seen.shape[1]):
        if seen[i, local] != 0:
            slots[i, k] = local
            k += 1
            seen[i, local] = 0
    count[i] = k


@wp.kernel
def _scatter_blocks(body_map: wp.array2d(dtype=wp.int32), slots: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                    com_rel: wp.array2d(dtype=wp.float32), exact: wp.array4d(dtype=wp.float32), split: wp.array4d(dtype=wp.float32),
                    exact_out: wp.array3d(dtype=wp.float32), split_out: wp.array3d(dtype=wp.float32)):
    """``dim = (n, slots)``: ``T R T^T`` of both blocks of each active slot into Steel's per-body (global) responses."""
    i, k = wp.tid()
    if k >= count[i]:
        return
    body = body_map[i, slots[i, k]]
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
                  work: wp.array2d(dtype=wp.float32), words: wp.array(dtype=wp.int32), v_out: wp.array(dtype=wp.float32)):
    """``dim = (n, dofs)``: ``v_out += dqd = -z`` for the articulations whose dynamics are active, ``z`` read where
    the solve left it (``Step.dof_words``: dof ``d`` at ``work[i, words[d]]``)."""
    i, d = wp.tid()
    if active[group_to_art[i]] != 0:
        v_out[dof_map[i, d]] = v_out[dof_map[i, d]] - work[i, words[d]]


class PropagationGroup:
    """The responses and the impulse propagation of one ``InertiaGroup`` (see the module docstring)."""

    def __init__(self, group, device, body_count: int):
        self.group, self.device = group, device
        robot, n = group.group.robot, group.n_instances
        local_of = np.full(max(body_count, 1), -1, dtype=np.int32)
        for i in range(n):
            local_of[group.group.body_map[i]] = np.arange(robot.n_bodies, dtype=np.int32)
        self.local_of = wp.array(local_of, dtype=wp.int32, device=device)
        self.slots = wp.zeros((n, robot.n_bodies), dtype=wp.int32, device=device)
        self.seen = wp.zeros((n, robot.n_bodies), dtype=wp.int32, device=device)
        self.count = wp.zeros(n, dtype=wp.int32, device=device)
        self.dof_body = wp.array(np.array([b for b, _ in robot.dof_body], dtype=np.int32), dtype=wp.int32, device=device)
        self.exact = wp.zeros((n, robot.n_bodies, 6, 6), dtype=wp.float32, device=device)
        self.split = wp.zeros_like(self.exact)
        self.weights = wp.ones((n, robot.n_dofs), dtype=wp.float32, device=device)
        self.rhs = wp.zeros((n, 6 * robot.n_bodies), dtype=wp.float32, device=device)

    def responses(self, steel) -> None:
        """Exact and split responses of the group's active bodies (those with a propagation row this step, read
        from the rows: Steel lists them in ``_propagation_body_list`` only on some paths, not on CUDA) into Steel's
        ``_propagation_body_response`` and ``_propagation_body_response_split`` (after Steel built the rows and
        counted its splits)."""
        g = self.group
        n, nd = g.n_instances, g.group.robot.n_dofs
        wp.launch(_split_weights, dim=(n, nd), device=self.device,
                  inputs=[g.body_map, self.dof_body, steel._body_to_joint, steel._propagation_joint_split], outputs=[self.weights])
        wp.launch(_active_slots, dim=n, device=self.device,
                  inputs=[g.group_to_art, steel._art_to_world, steel._propagation_constraint_count, steel._propagation_body_a,
                          steel._propagation_body_b, steel._body_to_articulation, self.local_of, self.seen],
                  outputs=[self.slots, self.count])
        g.solver.response_blocks(g.x, bodies=self.slots, count=self.count, out=self.exact, split=self.weights, split_out=self.split)
        wp.launch(_scatter_blocks, dim=self.slots.shape, device=self.device,
                  inputs=[g.body_map, self.slots, self.count, steel._propagation_body_com_rel, self.exact, self.split],
                  outputs=[steel._propagation_body_response, steel._propagation_body_response_split])

    def propagate(self, steel) -> None:
        """The group's accumulated impulses into ``v_out`` (and cleared); Steel refreshes the twists after."""
        g = self.group
        n = g.n_instances
        wp.launch(_origin_wrenches, dim=g.body_map.shape, device=self.device,
                  inputs=[g.body_map, steel._propagation_body_com_rel, steel._propagation_body_impulses, self.rhs])
        work, words = g.solver.solve(rhs=self.rhs, on=g.x).dof_words(g.u)
        wp.launch(_add_velocity, dim=(n, g.group.robot.n_dofs), device=self.device,
                  inputs=[g.dof_map, g.group_to_art, steel._dynamics_art_active, work, words], outputs=[steel._v_out])
