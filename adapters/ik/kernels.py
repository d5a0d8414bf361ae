"""The IK adapter's Warp kernels (launched by ``optimizer.IKOptimizerBranch``): the kinematics refresh
before every linearization (Newton's FK poses and motion subspaces), the gather of objective values into
the problem's words, the step's finish (scatter into Newton's dofs and the predicted reduction, one thread
or one warp per row; the warp-per-row one also integrates the proposed coordinates), Newton's two-pass
forward kinematics in one pass for few rows, and the fused proposed cost, ratio test and LM update.
Forward only: no adjoints.
"""

from __future__ import annotations

import warp as wp

from newton_branch.newton_ik._newton import JointType, jcalc_integrate, jcalc_motion_subspace, jcalc_transform, write_free_distance_motion_subspace

# forward-only kernels (the adapter records no tape): no adjoint code to compile
wp.set_module_options({"enable_backward": False})


@wp.kernel
def refresh_kinematics(
    select: int,
    accept: wp.array(dtype=wp.int32),
    body_q_proposed: wp.array2d(dtype=wp.transform),
    joint_type: wp.array(dtype=wp.int32),
    joint_parent: wp.array(dtype=wp.int32),
    joint_child: wp.array(dtype=wp.int32),
    joint_q_start: wp.array(dtype=wp.int32),
    joint_qd_start: wp.array(dtype=wp.int32),
    joint_axis: wp.array(dtype=wp.vec3),
    joint_dof_dim: wp.array2d(dtype=wp.int32),
    joint_X_p: wp.array(dtype=wp.transform),
    joint_q: wp.array2d(dtype=wp.float32),
    full_to_red: wp.array(dtype=wp.int32),
    dof_coord: wp.array(dtype=wp.int32),
    body_q: wp.array2d(dtype=wp.transform),
    S: wp.array2d(dtype=wp.spatial_vector),
    q_red: wp.array2d(dtype=wp.float32),
    S_red: wp.array2d(dtype=wp.spatial_vector),
):
    """The kinematics at the current coordinates, one thread per (row, joint), in one launch.

    Poses: with ``select``, rows whose last step was accepted take the proposed step's FK poses
    (``joint_q`` is that step's coordinates, bit for bit); other rows keep ``body_q``, the FK of
    unchanged coordinates. Then Newton's world-frame motion subspaces ``S`` (as
    ``_compute_motion_subspace_2d``) and the solved dofs' coordinates and subspaces ``q_red``, ``S_red``.
    Reads of ``body_q`` happen only on rows that no thread writes.
    """
    i, j = wp.tid()
    take = select != 0 and accept[i] != 0
    child = joint_child[j]
    if take:
        body_q[i, child] = body_q_proposed[i, child]
    parent = joint_parent[j]
    X_wpj = joint_X_p[j]
    if parent >= 0:
        if take:
            X_wpj = body_q_proposed[i, parent] * X_wpj
        else:
            X_wpj = body_q[i, parent] * X_wpj
    qd_start = joint_qd_start[j]
    row = S[i]
    if joint_type[j] == JointType.FREE or joint_type[j] == JointType.DISTANCE:
        write_free_distance_motion_subspace(X_wpj, wp.transform_get_translation(X_wpj), qd_start, row)
    else:
        jcalc_motion_subspace(joint_type[j], joint_axis, joint_q[i], joint_dof_dim[j, 0], joint_dof_dim[j, 1], X_wpj,
                              wp.transform_identity(), wp.vec3(), joint_q_start[j], qd_start, row)
    for d in range(qd_start, joint_qd_start[j + 1]):
        k = full_to_red[d]
        if k >= 0:
            q_red[i, k] = joint_q[i, dof_coord[d]]
            S_red[i, k] = row[d]


@wp.func
def _joint_local(j: int, joint_type: wp.array(dtype=wp.int32), joint_axis: wp.array(dtype=wp.vec3), joint_qd_start: wp.array(dtype=wp.int32),
                 joint_dof_dim: wp.array2d(dtype=wp.int32), joint_X_p: wp.array(dtype=wp.transform), joint_X_c: wp.array(dtype=wp.transform),
                 joint_q_start: wp.array(dtype=wp.int32), q: wp.array(dtype=wp.float32)) -> wp.transform:
    """Joint ``j``'s parent-to-child transform at coordinates ``q``, as Newton's ``_fk_local`` computes it."""
    X_j = jcalc_transform(joint_type[j], joint_axis, joint_qd_start[j], joint_dof_dim[j, 0], joint_dof_dim[j, 1], q, joint_q_start[j])
    return joint_X_p[j] * X_j * wp.transform_inverse(joint_X_c[j])


@wp.kernel
def fk_one_pass(joint_type: wp.array(dtype=wp.int32), joint_articulation: wp.array(dtype=wp.int32), joint_q: wp.array2d(dtype=wp.float32),
                joint_q_start: wp.array(dtype=wp.int32), joint_qd_start: wp.array(dtype=wp.int32), joint_axis: wp.array(dtype=wp.vec3),
                joint_dof_dim: wp.array2d(dtype=wp.int32), joint_X_p: wp.array(dtype=wp.transform), joint_X_c: wp.array(dtype=wp.transform),
                joint_parent: wp.array(dtype=wp.int32), joint_child: wp.array(dtype=wp.int32), joint_ancestor: wp.array(dtype=wp.int32),
                X_local: wp.array2d(dtype=wp.transform), body_q: wp.array2d(dtype=wp.transform)):
    """Newton's ``_fk_two_pass`` (``_fk_local`` then ``fk_accum``) in one launch, a thread per (row, joint):
    each thread forms the local transforms of its joint's ancestors itself, in ``fk_accum``'s order, so
    the poses are the same products; ``X_local`` gets the thread's own joint's. For few rows, where the
    launch costs more than the repeated work."""
    i, j = wp.tid()
    if joint_articulation[j] < 0:
        return
    q = joint_q[i]
    Xw = _joint_local(j, joint_type, joint_axis, joint_qd_start, joint_dof_dim, joint_X_p, joint_X_c, joint_q_start, q)
    X_local[i, j] = Xw
    root = j
    a = joint_ancestor[root]
    while a >= 0:
        Xw = _joint_local(a, joint_type, joint_axis, joint_qd_start, joint_dof_dim, joint_X_p, joint_X_c, joint_q_start, q) * Xw
        root = a
        a = joint_ancestor[a]
    parent = joint_parent[root]
    if parent >= 0:
        Xw = body_q[i, parent] * Xw
    body_q[i, joint_child[j]] = Xw


@wp.kernel
def gather_words(src: wp.array2d(dtype=wp.float32), problem: wp.array(dtype=wp.int32), items: wp.array(dtype=wp.int32), words: int,
                  first: int, dst: wp.array2d(dtype=wp.float32)):
    """Per row ``i``: the values of items ``items`` of problem ``problem[i]`` (``src`` ``(P|1, (E|1) * words)``,
    clamped, so one row or item is shared) into columns ``first ..`` of ``dst`` ``(B, E_term * words)``."""
    i, j = wp.tid()
    k = j // words
    c = j - k * words
    row = wp.min(problem[i], src.shape[0] - 1)
    col = wp.min(items[k], src.shape[1] // words - 1) * words + c
    dst[i, first * words + j] = src[row, col]


FINISH_LANES = 32  # threads per row of finish_step_tiled (one warp)


@wp.func
def _predicted_share(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                     full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), i: int, lane: int, lanes: int) -> float:
    """Row ``i``'s lane ``lane`` of ``lanes``: its share ``0.5 (lambda |dz|^2 + |y|^2)`` of native's predicted
    reduction over the dofs ``lane, lane + lanes, ..`` and the words of ``y`` likewise (``_finish_row``)."""
    sq = wp.float32(0.0)
    for d in range(lane, full_to_red.shape[0], lanes):
        k = full_to_red[d]
        if k >= 0:
            v = work[i, dof_word[k]]
            sq += v * v
    dec = wp.float32(0.0)
    for k in range(lane, y_word.shape[0], lanes):
        y = work[i, y_word[k]]
        dec += y * y
    return 0.5 * (lam[i] * sq + dec)


@wp.func
def _finish_row(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), dq: wp.array2d(dtype=wp.float32),
                i: int, lane: int, lanes: int) -> float:
    """Row ``i``, words ``lane, lane + lanes, ..``: scatter the solved step (dof ``k`` at
    ``work[i, dof_word[k]]``, ``Step.dof_words``) into Newton's dof vector (exact zeros on locked
    dofs) and return this lane's share of native's predicted reduction ``0.5 dz^T (lambda dz - g)``.
    With ``(J^T J + lambda I) dz = -g`` that is ``0.5 (lambda |dz|^2 + g^T H^-1 g)``, and
    ``g^T H^-1 g = |y|^2`` for the factorization's forward-substitution vector ``y`` (at
    ``work[i, y_word[k]]``, ``Step.decrement_words``)."""
    for d in range(lane, full_to_red.shape[0], lanes):
        k = full_to_red[d]
        v = wp.float32(0.0)
        if k >= 0:
            v = work[i, dof_word[k]]
        dq[i, d] = v
    return _predicted_share(work, dof_word, y_word, full_to_red, lam, i, lane, lanes)


@wp.kernel
def finish_step(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                 full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), dq: wp.array2d(dtype=wp.float32),
                 pred: wp.array(dtype=wp.float32)):
    """One thread per row (``_finish_row``): for many rows."""
    i = wp.tid()
    pred[i] = _finish_row(work, dof_word, y_word, full_to_red, lam, dq, i, 0, 1)


@wp.kernel(module="unique", enable_backward=False)  # its own module: launched at block_dim 32, which would compile the whole module again
def finish_step_tiled(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                       full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), dq: wp.array2d(dtype=wp.float32),
                       pred: wp.array(dtype=wp.float32)):
    """One block of ``FINISH_LANES`` threads per row (``wp.launch_tiled``), summed by one block
    reduction: a row waits for about one load instead of one per word. For few rows, where latency
    is the cost (H100, G1 B = 16: 6 us per call against 19 us for one thread per row)."""
    i, lane = wp.tid()
    total = wp.tile_sum(wp.tile(_finish_row(work, dof_word, y_word, full_to_red, lam, dq, i, lane, wp.block_dim())))
    if lane == 0:
        pred[i] = wp.tile_extract(total, 0)


@wp.kernel(module="unique", enable_backward=False)  # its own module: launched at block_dim 32
def finish_integrate_tiled(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                           full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32),
                           joint_type: wp.array(dtype=wp.int32), joint_parent: wp.array(dtype=wp.int32), joint_child: wp.array(dtype=wp.int32),
                           joint_q_start: wp.array(dtype=wp.int32), joint_qd_start: wp.array(dtype=wp.int32),
                           joint_dof_dim: wp.array2d(dtype=wp.int32), joint_X_c: wp.array(dtype=wp.transform), body_com: wp.array(dtype=wp.vec3),
                           joint_q: wp.array2d(dtype=wp.float32), qd_zero: wp.array2d(dtype=wp.float32), dt: float,
                           dq: wp.array2d(dtype=wp.float32), pred: wp.array(dtype=wp.float32), joint_q_out: wp.array2d(dtype=wp.float32),
                           qd_scratch: wp.array2d(dtype=wp.float32)):
    """``finish_step_tiled`` and Newton's ``_integrate_dq_dof`` in one launch: one block of ``FINISH_LANES``
    threads per row, a lane per joint. Each lane scatters its joint's dofs of the solved step into ``dq``
    (exact zeros on held dofs) and integrates that joint into ``joint_q_out`` as Newton's ``_integrate_dq``
    calls ``jcalc_integrate``: the step as the joint velocity, zero acceleration (``qd_zero``, never
    written), time ``dt``; ``qd_scratch`` takes the velocities it writes (read by no one). ``pred``:
    native's predicted reduction (``_finish_row``'s order)."""
    i, lane = wp.tid()
    lanes = wp.block_dim()
    for j in range(lane, joint_type.shape[0], lanes):
        first = joint_qd_start[j]
        for d in range(first, joint_qd_start[j + 1]):
            k = full_to_red[d]
            v = wp.float32(0.0)
            if k >= 0:
                v = work[i, dof_word[k]]
            dq[i, d] = v
        jcalc_integrate(joint_parent[j], joint_X_c[j], body_com[joint_child[j]], joint_type[j], joint_q[i], dq[i], qd_zero[i],
                        joint_q_start[j], first, joint_dof_dim[j, 0], joint_dof_dim[j, 1], dt, joint_q_out[i], qd_scratch[i])
    # the predicted reduction in finish_step_tiled's order, bit for bit (its lanes stride over dofs, not joints)
    total = wp.tile_sum(wp.tile(_predicted_share(work, dof_word, y_word, full_to_red, lam, i, lane, lanes)))
    if lane == 0:
        pred[i] = wp.tile_extract(total, 0)


_vec8 = wp.types.vector(length=8, dtype=wp.float32)


@wp.func
def _load8(r: wp.array2d(dtype=wp.float32), row: int, i: int) -> _vec8:
    """``r[row, i : i + 8]``, the eight loads issued together (a thread per row then waits for about one
    load per eight words instead of one per word; the constant loops over it unroll)."""
    return _vec8(r[row, i], r[row, i + 1], r[row, i + 2], r[row, i + 3], r[row, i + 4], r[row, i + 5], r[row, i + 6], r[row, i + 7])


@wp.func
def _sum_of_squares(r: wp.array2d(dtype=wp.float32), row: int, n: int) -> float:
    """``sum r[row, i]^2`` over ``i < n`` in order (``compute_costs``' sum, the same float32 result), eight
    loads at a time (``_load8``)."""
    cost = float(0.0)
    full = n - n % 8
    for i in range(0, full, 8):
        v = _load8(r, row, i)
        for k in range(8):
            cost += v[k] * v[k]
    for i in range(full, n):
        a = r[row, i]
        cost += a * a
    return cost


@wp.func
def _copy_row(src: wp.array2d(dtype=wp.float32), dst: wp.array2d(dtype=wp.float32), row: int, n: int):
    """``dst[row, :n] = src[row, :n]``, eight loads issued before their stores (``_load8``)."""
    full = n - n % 8
    for i in range(0, full, 8):
        v = _load8(src, row, i)
        for k in range(8):
            dst[row, i + k] = v[k]
    for i in range(full, n):
        dst[row, i] = src[row, i]


@wp.kernel(module="unique", enable_backward=False)  # its own module: the adapter's other kernels keep their cache entries
def cost_accept_update(joint_q_proposed: wp.array2d(dtype=wp.float32), residuals_proposed: wp.array2d(dtype=wp.float32),
                        pred_reduction: wp.array(dtype=wp.float32), rho_min: float, n_coords: int, n_residuals: int,
                        lambda_factor: float, lambda_min: float, lambda_max: float,
                        joint_q: wp.array2d(dtype=wp.float32), residuals: wp.array2d(dtype=wp.float32), costs: wp.array(dtype=wp.float32),
                        costs_proposed: wp.array(dtype=wp.float32), accept: wp.array(dtype=wp.int32), lambda_values: wp.array(dtype=wp.float32)):
    """One thread per row: the tail of ``IKOptimizerLM._step`` (Newton 1.8.0) in one launch instead of three,
    in Newton's arithmetic and order: the proposed step's cost (``compute_costs``' sum), the ratio test
    (``_accept_reject``) and the state update (``_update_lm_state``); the row loops issue their loads
    eight at a time (``_sum_of_squares``, ``_copy_row``)."""
    row = wp.tid()
    cost = _sum_of_squares(residuals_proposed, row, n_residuals)
    costs_proposed[row] = cost
    rho = (costs[row] - cost) / (pred_reduction[row] + 1.0e-8)
    if rho >= rho_min:
        accept[row] = wp.int32(1)
        _copy_row(joint_q_proposed, joint_q, row, n_coords)
        _copy_row(residuals_proposed, residuals, row, n_residuals)
        costs[row] = cost
        lambda_values[row] = lambda_values[row] / lambda_factor
    else:
        accept[row] = wp.int32(0)
        new_lambda = lambda_values[row] * lambda_factor
        lambda_values[row] = wp.clamp(new_lambda, lambda_min, lambda_max)
