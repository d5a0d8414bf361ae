"""Kernels of the trajectory optimizers: temporal residuals, the assembly of the block-tridiagonal
superblocks, per-trajectory reductions, fixed and padded frames' masks, the native block-Thomas Cholesky.

Shapes (``P`` problems, ``T`` frames, ``D`` dofs, ``C`` coordinates, ``R`` per-frame residuals, ``K``
temporal objectives, ``kb`` frames per superblock, ``S = ceil(T / kb)`` superblocks, ``m = kb * D``):

* rows: ``p * T + t``; ``joint_q (P*T, C)``, residuals ``(P*T, R)``, Jacobian ``(P*T, R, D)``;
* ``frame_state (P*T,)``: ``FREE``, ``FIXED`` or ``PADDED`` (at or after the problem's frame count);
* ``temporal``, ``slope (P, K, T, D)``: objective ``k``'s residual at stencil start ``t`` (0 where it does not
  fit) and its Jacobian on frame ``t + i``, ``slope * coef[k, i]``;
* ``d_bar (P, S, m, m)``: diagonal superblocks; ``l_bar (P, max(S-1, 1), m, m)``: ``l_bar[p, s]`` is the
  block ``(s + 1, s)``; ``b_bar (P, S, m)``: the gradient ``J^T r``. Frame ``t`` is entry ``(t % kb) * D + d``
  of superblock ``t // kb``; frames ``t >= T`` are padding. Fixed and padded frames are identity rows and
  columns with zero gradient.
"""

from __future__ import annotations

import functools

import warp as wp

FREE, FIXED, PADDED = 0, 1, 2


@wp.kernel
def stencil_residuals(joint_q: wp.array2d(dtype=wp.float32), frame_count: wp.array(dtype=wp.int32), dof_coord: wp.array(dtype=wp.int32),
                      coef: wp.array(dtype=wp.float32), width: int, n_frames: int, k: int,
                      out: wp.array4d(dtype=wp.float32), slope: wp.array4d(dtype=wp.float32)):
    """A linear stencil (smoothness): ``out[p, k, t, d] = sum_i coef[i] q[p*T + t + i, coord(d)]`` and
    slope 1 where the stencil fits the problem's frames, else 0."""
    p, t, d = wp.tid()
    c = dof_coord[d]
    v = float(0.0)
    s = float(0.0)
    if c >= 0 and t + width <= frame_count[p]:
        for i in range(width):
            v += coef[i] * joint_q[p * n_frames + t + i, c]
        s = 1.0
    out[p, k, t, d] = v
    slope[p, k, t, d] = s


@wp.kernel
def velocity_hinge_residuals(joint_q: wp.array2d(dtype=wp.float32), frame_count: wp.array(dtype=wp.int32), dof_coord: wp.array(dtype=wp.int32),
                             limit: wp.array(dtype=wp.float32), inv_dt: float, weight: float, n_frames: int, k: int,
                             out: wp.array4d(dtype=wp.float32), slope: wp.array4d(dtype=wp.float32)):
    """The velocity-limit hinge of frames ``(t, t+1)``: ``v = (q_{t+1} - q_t) / dt``; above the limit
    ``weight (|v| - limit)`` with slope ``weight sign(v)`` (on ``x = v``), else exactly 0 and 0."""
    p, t, d = wp.tid()
    c = dof_coord[d]
    r = float(0.0)
    s = float(0.0)
    if c >= 0 and t + 2 <= frame_count[p]:
        row = p * n_frames + t
        v = (joint_q[row + 1, c] - joint_q[row, c]) * inv_dt
        excess = wp.abs(v) - limit[d]
        if excess > 0.0:
            r = weight * excess
            s = wp.where(v > 0.0, weight, -weight)
    out[p, k, t, d] = r
    slope[p, k, t, d] = s


@wp.kernel
def anchor_residuals(joint_q: wp.array2d(dtype=wp.float32), frame_count: wp.array(dtype=wp.int32), dof_coord: wp.array(dtype=wp.int32),
                     slot: wp.array(dtype=wp.int32), anchor: wp.array3d(dtype=wp.float32), weight: float, n_frames: int, k: int,
                     out: wp.array4d(dtype=wp.float32), slope: wp.array4d(dtype=wp.float32)):
    """A frame anchor: ``weight (q - anchor[p, slot[t], d])`` and slope ``weight`` on the listed frames
    (``slot[t] >= 0``) before the problem's count, else 0."""
    p, t, d = wp.tid()
    c = dof_coord[d]
    i = slot[t]
    r = float(0.0)
    s = float(0.0)
    if c >= 0 and i >= 0 and t < frame_count[p]:
        r = weight * (joint_q[p * n_frames + t, c] - anchor[p, i, d])
        s = weight
    out[p, k, t, d] = r
    slope[p, k, t, d] = s


@wp.kernel
def frame_blocks(jacobian: wp.array3d(dtype=wp.float32), residuals: wp.array2d(dtype=wp.float32), frame_state: wp.array(dtype=wp.int32),
                 lam: wp.array(dtype=wp.float32), n_frames: int, kb: int, n_dofs: int, n_residuals: int,
                 d_bar: wp.array4d(dtype=wp.float32), b_bar: wp.array3d(dtype=wp.float32)):
    """Per frame slot ``f`` of every superblock: ``J_f^T J_f + lambda I`` into its diagonal block and
    ``J_f^T r_f`` into the gradient; identity and zero for fixed and padded frames. Entries between two
    frames of one superblock are left to ``temporal_blocks`` (zeroed before)."""
    p, f, a, b = wp.tid()
    s = f // kb
    o = (f - s * kb) * n_dofs
    state = int(PADDED)
    if f < n_frames:
        state = frame_state[p * n_frames + f]
    if state != FREE:
        d_bar[p, s, o + a, o + b] = wp.where(a == b, 1.0, 0.0)
        if b == 0:
            b_bar[p, s, o + a] = 0.0
        return
    row = p * n_frames + f
    h = float(0.0)
    for r in range(n_residuals):
        h += jacobian[row, r, a] * jacobian[row, r, b]
    if a == b:
        h += lam[p]
    d_bar[p, s, o + a, o + b] = h
    if b == 0:
        g = float(0.0)
        for r in range(n_residuals):
            g += jacobian[row, r, a] * residuals[row, r]
        b_bar[p, s, o + a] = g


@wp.kernel
def temporal_blocks(temporal: wp.array4d(dtype=wp.float32), slope: wp.array4d(dtype=wp.float32), coef: wp.array2d(dtype=wp.float32),
                    width: wp.array(dtype=wp.int32), n_objectives: int, frame_count: wp.array(dtype=wp.int32),
                    frame_state: wp.array(dtype=wp.int32), dof_coord: wp.array(dtype=wp.int32), n_frames: int, kb: int, n_dofs: int,
                    d_bar: wp.array4d(dtype=wp.float32), l_bar: wp.array4d(dtype=wp.float32), b_bar: wp.array3d(dtype=wp.float32)):
    """The temporal terms of free frame ``t``, dof ``d``: its diagonal entry, its couplings to the free
    frames ``t + 1 .. t + kb`` (in its superblock or the next) and its gradient, gathered over every
    stencil that reads it (Jacobian ``slope * coef``). Each entry has one writer (the earlier frame of a pair)."""
    p, t, d = wp.tid()
    if frame_state[p * n_frames + t] != FREE or dof_coord[d] < 0:
        return
    count = frame_count[p]
    diag = float(0.0)
    grad = float(0.0)
    for k in range(n_objectives):
        w = width[k]
        for i in range(w):
            start = t - i
            if start >= 0 and start + w <= count:
                j = coef[k, i] * slope[p, k, start, d]
                diag += j * j
                grad += j * temporal[p, k, start, d]
    s = t // kb
    o = (t - s * kb) * n_dofs + d
    d_bar[p, s, o, o] += diag
    b_bar[p, s, o] += grad
    for delta in range(1, kb + 1):
        t2 = t + delta
        if t2 < count:
            if frame_state[p * n_frames + t2] == FREE:
                h = float(0.0)
                for k in range(n_objectives):
                    w = width[k]
                    for i in range(w - delta):
                        start = t - i
                        if start >= 0 and start + w <= count:
                            g = slope[p, k, start, d]
                            h += coef[k, i] * coef[k, i + delta] * g * g
                s2 = t2 // kb
                o2 = (t2 - s2 * kb) * n_dofs + d
                if s2 == s:
                    d_bar[p, s, o2, o] += h
                    d_bar[p, s, o, o2] += h
                else:
                    l_bar[p, s, o2, o] += h


@wp.kernel
def trajectory_costs(residuals: wp.array2d(dtype=wp.float32), temporal: wp.array4d(dtype=wp.float32), frame_state: wp.array(dtype=wp.int32),
                     n_frames: int, n_residuals: int, costs: wp.array(dtype=wp.float32)):
    """Per trajectory (tiled, one block): ``sum r^2`` over the rows of its frames before its count and
    every smoothness residual (Newton's cost, ``compute_costs``, summed over the trajectory)."""
    p, lane = wp.tid()
    n = wp.block_dim()
    acc = float(0.0)
    for t in range(lane, n_frames, n):
        row = p * n_frames + t
        if frame_state[row] != PADDED:
            for r in range(n_residuals):
                v = residuals[row, r]
                acc += v * v
    K = temporal.shape[1]
    D = temporal.shape[3]
    for i in range(lane, K * n_frames * D, n):
        k = i // (n_frames * D)
        j = i - k * n_frames * D
        v = temporal[p, k, j // D, j - (j // D) * D]
        acc += v * v
    total = wp.tile_sum(wp.tile(acc))
    costs[p] = total[0]


@wp.kernel
def predicted_reduction(x: wp.array3d(dtype=wp.float32), b_bar: wp.array3d(dtype=wp.float32), lam: wp.array(dtype=wp.float32),
                        pred: wp.array(dtype=wp.float32)):
    """Per trajectory (tiled): Newton's ``0.5 dz^T (lambda dz - g)`` over its superblocks (``dz`` is
    zero on fixed and padded frames)."""
    p, lane = wp.tid()
    n = wp.block_dim()
    S = x.shape[1]
    m = x.shape[2]
    lp = lam[p]
    acc = float(0.0)
    for i in range(lane, S * m, n):
        s = i // m
        j = i - s * m
        z = x[p, s, j]
        acc += z * (lp * z - b_bar[p, s, j])
    total = wp.tile_sum(wp.tile(acc))
    pred[p] = 0.5 * total[0]


@wp.kernel
def scatter_step(x: wp.array3d(dtype=wp.float32), frame_state: wp.array(dtype=wp.int32), n_frames: int, kb: int, n_dofs: int,
                 dq: wp.array2d(dtype=wp.float32)):
    """Newton's per-row dof step from the superblock solution; exact zeros on fixed and padded frames."""
    row, d = wp.tid()
    p = row // n_frames
    t = row - p * n_frames
    s = t // kb
    v = float(0.0)
    if frame_state[row] == FREE:
        v = x[p, s, (t - s * kb) * n_dofs + d]
    dq[row, d] = v


@wp.kernel
def keep_held_rows(frame_state: wp.array(dtype=wp.int32), joint_q: wp.array2d(dtype=wp.float32), joint_q_proposed: wp.array2d(dtype=wp.float32)):
    """Fixed and padded rows of the proposal are the current coordinates, bit for bit."""
    row, c = wp.tid()
    if frame_state[row] != FREE:
        joint_q_proposed[row, c] = joint_q[row, c]


@wp.kernel
def accept_rows(accept: wp.array(dtype=wp.int32), n_frames: int, joint_q_proposed: wp.array2d(dtype=wp.float32),
                residuals_proposed: wp.array2d(dtype=wp.float32), temporal_proposed: wp.array4d(dtype=wp.float32),
                joint_q: wp.array2d(dtype=wp.float32), residuals: wp.array2d(dtype=wp.float32), temporal: wp.array4d(dtype=wp.float32)):
    """Rows of accepted trajectories take the proposal's coordinates and residuals (per frame and temporal)."""
    row = wp.tid()
    p = row // n_frames
    if accept[p] == 0:
        return
    t = row - p * n_frames
    for c in range(joint_q.shape[1]):
        joint_q[row, c] = joint_q_proposed[row, c]
    for r in range(residuals.shape[1]):
        residuals[row, r] = residuals_proposed[row, r]
    for k in range(temporal.shape[1]):
        for d in range(temporal.shape[3]):
            temporal[p, k, t, d] = temporal_proposed[p, k, t, d]


@wp.kernel
def update_trajectories(accept: wp.array(dtype=wp.int32), costs_proposed: wp.array(dtype=wp.float32), lambda_factor: float,
                        lambda_min: float, lambda_max: float, costs: wp.array(dtype=wp.float32), lam: wp.array(dtype=wp.float32)):
    """Newton's ``_update_lm_state`` per trajectory: accepted ones take the proposed cost and divide
    their damping by ``lambda_factor``; rejected ones multiply it, clamped to ``[lambda_min, lambda_max]``."""
    p = wp.tid()
    if accept[p] == 1:
        costs[p] = costs_proposed[p]
        lam[p] = lam[p] / lambda_factor
    else:
        lam[p] = wp.clamp(lam[p] * lambda_factor, lambda_min, lambda_max)


@functools.cache
def thomas_kernel(m: int):
    """The native block-tridiagonal Cholesky (block Thomas) for superblocks of width ``m``: one block of
    threads per trajectory, a forward pass factoring ``L_s L_s^T = D_s - W_s W_s^T`` with
    ``W_s = E_s L_{s-1}^-T`` and solving ``L y = -b``, then a backward pass ``L^T x = y``. Factors,
    ``W_s^T`` and ``y`` stream through global workspaces, at most three ``m x m`` tiles live at a time.

    Arrays: ``d_bar (P, S, m, m)``, ``l_bar (P, max(S-1, 1), m, m)``, ``b_bar (P, S, m, 1)``; workspaces
    ``L (P, S, m, m)``, ``Wt (P, max(S-1, 1), m, m)``, ``y (P, S, m, 1)``; output ``x (P, S, m, 1)``.
    """
    M = m

    def thomas(d_bar: wp.array4d(dtype=wp.float32), l_bar: wp.array4d(dtype=wp.float32), b_bar: wp.array4d(dtype=wp.float32), n_super: int,
               L: wp.array4d(dtype=wp.float32), Wt: wp.array4d(dtype=wp.float32), y: wp.array4d(dtype=wp.float32), x: wp.array4d(dtype=wp.float32)):
        p = wp.tid()
        A = wp.tile_load(d_bar[p, 0], shape=(M, M))
        r = wp.tile_map(wp.neg, wp.tile_load(b_bar[p, 0], shape=(M, 1)))
        wp.tile_cholesky_inplace(A)
        wp.tile_store(L[p, 0], A)
        wp.tile_store(y[p, 0], wp.tile_lower_solve(A, r))
        for s in range(1, n_super):
            Lp = wp.tile_load(L[p, s - 1], shape=(M, M))
            E = wp.tile_load(l_bar[p, s - 1], shape=(M, M))
            Ws = wp.tile_lower_solve(Lp, wp.tile_transpose(E))  # W_s^T = L_{s-1}^-1 E_s^T
            wp.tile_store(Wt[p, s - 1], Ws)
            A = wp.tile_load(d_bar[p, s], shape=(M, M))
            wp.tile_matmul(wp.tile_transpose(Ws), Ws, A, alpha=-1.0)
            r = wp.tile_map(wp.neg, wp.tile_load(b_bar[p, s], shape=(M, 1)))
            wp.tile_matmul(wp.tile_transpose(Ws), wp.tile_load(y[p, s - 1], shape=(M, 1)), r, alpha=-1.0)
            wp.tile_cholesky_inplace(A)
            wp.tile_store(L[p, s], A)
            wp.tile_store(y[p, s], wp.tile_lower_solve(A, r))
        last = n_super - 1
        Ll = wp.tile_load(L[p, last], shape=(M, M))
        wp.tile_store(x[p, last], wp.tile_upper_solve(wp.tile_transpose(Ll), wp.tile_load(y[p, last], shape=(M, 1))))
        for i in range(1, n_super):
            s = last - i
            z = wp.tile_load(y[p, s], shape=(M, 1))
            wp.tile_matmul(wp.tile_load(Wt[p, s], shape=(M, M)), wp.tile_load(x[p, s + 1], shape=(M, 1)), z, alpha=-1.0)
            Ls = wp.tile_load(L[p, s], shape=(M, M))
            wp.tile_store(x[p, s], wp.tile_upper_solve(wp.tile_transpose(Ls), z))

    thomas.__name__ = thomas.__qualname__ = f"block_thomas_{m}"
    return wp.kernel(enable_backward=False, module="unique")(thomas)
