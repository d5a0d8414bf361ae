"""LANES worker (``Schedule.instance_blocks``): one cooperative block per ``k`` instances, table-driven.

A block of ``k x width`` threads (``width``: the plan's widest level) solves ``k`` consecutive instances: in
level ``l`` lane ``t`` runs group ``t // k`` of that level for instance ``first + t % k`` (a warp of a ``k = 32``
block runs one front), and a block barrier publishes the level before the next reads it. Race freedom: fronts
of one level are independent, a front writes only its own segments and reads only what earlier levels wrote
(children's messages up, ancestors' solutions down), each behind a barrier.

On CUDA the barrier is ``__syncthreads()`` (launch ``blocks x (k x width)`` at ``block_dim = k x width``); each
driver is compiled under ``__launch_bounds__`` (the plan-specialised one at its block, this shared one at
1024: a block of ``b`` threads has ``65536 / b`` registers per thread). Warp's CPU backend runs threads one
after another, so there ``*_sequential`` drivers run a level's lanes in order (a valid interleaving of the
barrier program). The plan-specialised variant (``codegen.specialized``) uses the same helpers.
"""

from __future__ import annotations

import warp as wp

from ..schedule import MAX_BLOCK_DIM
from .fronts import Columns, FrontTables, _front_down, _front_up, active_end

wp.set_module_options({"enable_backward": False})


@wp.func_native("WP_TILE_SYNC();")
def block_barrier():
    """Every thread of the block waits here until all have arrived and their writes are visible:
    Warp's tile barrier, ``__syncthreads()`` on CUDA; on the CPU a fiber switch in a cooperative
    block (``wp.config.enable_cpu_blocks``), else nothing (one thread per block)."""


@wp.func
def lane_work(tid: int, k: int, block: int, n_instances: int):
    """Thread ``tid`` of a LANES launch: (instance, front slot within the level); slot ``-1`` for a
    lane past the last instance (it only takes part in the barriers)."""
    b = tid // block
    lane = tid - b * block
    i = b * k + lane % k
    return wp.min(i, n_instances - 1), wp.where(i < n_instances, lane // k, -1)


@wp.func
def _level_up(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
              X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
              inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32),
              level_start: wp.array(dtype=wp.int32), group_start: wp.array(dtype=wp.int32),
              group_fronts: wp.array(dtype=wp.int32), level: int, i: int, j: int, refactor: int, cols: Columns):
    g = level_start[level] + j
    if j >= 0 and g < level_start[level + 1]:
        for kk in range(group_start[g], group_start[g + 1]):
            _front_up(t, work, flags, X, S, inject, rhs_in, i, group_fronts[kk], refactor, cols, 0, active_end(cols, i, cols.n))


@wp.func
def _level_down(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                S: wp.array3d(dtype=wp.spatial_vector), level_start: wp.array(dtype=wp.int32),
                group_start: wp.array(dtype=wp.int32), group_fronts: wp.array(dtype=wp.int32), level: int, i: int, j: int,
                cols: Columns):
    g = level_start[level] + j
    if j >= 0 and g < level_start[level + 1]:
        start = group_start[g]
        end = group_start[g + 1]
        for kk in range(end - start):
            _front_down(t, work, X, S, i, group_fronts[end - 1 - kk], cols, 0, active_end(cols, i, cols.n))


@wp.kernel(launch_bounds=MAX_BLOCK_DIM)
def lanes_kernel(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
                 X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
                 inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32),
                 level_start: wp.array(dtype=wp.int32), group_start: wp.array(dtype=wp.int32),
                 group_fronts: wp.array(dtype=wp.int32), k: int, block: int, refactor: int,
                 cols: Columns):
    """Instance blocks (CUDA, ``dim = blocks x block`` at ``block_dim = block``): every level up
    (factoring if ``refactor``), then every level down, a barrier after each."""
    i, j = lane_work(wp.tid(), k, block, work.shape[0])
    n_levels = level_start.shape[0] - 1
    for level in range(n_levels):
        _level_up(t, work, flags, X, S, inject, rhs_in, level_start, group_start, group_fronts, level, i, j, refactor, cols)
        block_barrier()
    for ll in range(n_levels):
        _level_down(t, work, X, S, level_start, group_start, group_fronts, n_levels - 1 - ll, i, j, cols)
        block_barrier()


@wp.kernel
def lanes_kernel_sequential(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
                            X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
                            inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32),
                            level_start: wp.array(dtype=wp.int32), group_start: wp.array(dtype=wp.int32),
                            group_fronts: wp.array(dtype=wp.int32), k: int, block: int, refactor: int,
                            cols: Columns):
    """``lanes_kernel`` on the CPU (``dim = blocks``): the lanes of each level in order."""
    b = wp.tid()
    n_levels = level_start.shape[0] - 1
    for level in range(n_levels):
        for lane in range(block):
            i, j = lane_work(b * block + lane, k, block, work.shape[0])
            _level_up(t, work, flags, X, S, inject, rhs_in, level_start, group_start, group_fronts, level, i, j, refactor, cols)
    for ll in range(n_levels):
        for lane in range(block):
            i, j = lane_work(b * block + lane, k, block, work.shape[0])
            _level_down(t, work, X, S, level_start, group_start, group_fronts, n_levels - 1 - ll, i, j, cols)
