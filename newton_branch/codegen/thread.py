"""THREAD kernels, table-driven (``runtime.drivers.thread``): a thread per (instance, group), or per front row.

``up_kernel``, ``down_kernel`` and ``fused_kernel`` run the front operators of ``codegen.fronts`` (eqs. 3-6) over a
launch's groups for the ``levels``/``paths`` schedules and, all in one launch, the ``serial`` one; the BLOCK
schedules (``runtime.drivers.block``) assemble their fronts with ``gather_kernel`` before the tile launches and
sweep down with ``down_kernel`` after them. Every structural quantity comes from ``FrontTables``.
"""

from __future__ import annotations

import warp as wp

from .fronts import (
    OWN_MODULE,
    Columns,
    FrontTables,
    _add_front,
    _add_source_matrix,
    _add_source_rhs,
    _entry,
    _front_down,
    _front_offset,
    _front_up,
    _h,
    _pair_value,
    _rhs_value,
    _zero_front,
    _zero_rhs,
    active_end,
)


@wp.func
def _worker(tid: int, n_instances: int, first_group: int):
    """Thread ``tid`` of a launch over groups ``first_group ..``: (instance, group). Instances vary
    fastest, so a warp runs one group (no divergence) over consecutive instances, whose words are
    adjacent in the instance-minor workspace (coalesced)."""
    return tid % n_instances, first_group + tid // n_instances


@wp.func
def _column_worker(tid: int, n_instances: int, first_group: int, n_groups: int, split: int, n_cols: int):
    """Thread ``tid`` of a launch over groups ``first_group ..`` as (instance, group, columns ``c0 .. c1 - 1``):
    with ``split`` a thread per column of a sweep on the kept factors (``dim = B x groups x columns``, one
    column each); else every column in turn (``dim = B x groups``). Instances vary fastest, then groups."""
    i, g = _worker(tid, n_instances, first_group)
    c0 = int(0)
    c1 = n_cols
    if split != 0:
        rest = tid // n_instances
        g = first_group + rest % n_groups
        c0 = rest // n_groups
        c1 = c0 + 1
    return i, g, c0, c1


@wp.kernel(**OWN_MODULE)
def up_kernel(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
              X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
              inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32),
              group_start: wp.array(dtype=wp.int32), group_fronts: wp.array(dtype=wp.int32),
              first_group: int, refactor: int, cols: Columns, n_groups: int, split: int):
    """Upward phase of the launch's ``n_groups`` groups ``first_group ..`` (``dim = B x groups``): assemble and factor every
    front (if ``refactor``; else keep its factors), assemble its right-hand sides and sweep up; with ``split`` (no
    ``refactor``) a thread per column (``dim = B x groups x cols.n``)."""
    i, g, c0, c1 = _column_worker(wp.tid(), work.shape[0], first_group, n_groups, split, cols.n)
    c1 = active_end(cols, i, c1)
    for k in range(group_start[g], group_start[g + 1]):
        _front_up(t, work, flags, X, S, inject, rhs_in, i, group_fronts[k], refactor, cols, c0, c1)


@wp.kernel(**OWN_MODULE)
def down_kernel(t: FrontTables, work: wp.array2d(dtype=wp.float32),
                X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
                group_start: wp.array(dtype=wp.int32), group_fronts: wp.array(dtype=wp.int32),
                first_group: int, cols: Columns, n_groups: int, split: int):
    """Downward sweep and recoveries of the groups' fronts, parents first (``split``: a thread per column)."""
    i, g, c0, c1 = _column_worker(wp.tid(), work.shape[0], first_group, n_groups, split, cols.n)
    c1 = active_end(cols, i, c1)
    start = group_start[g]
    end = group_start[g + 1]
    for kk in range(end - start):
        _front_down(t, work, X, S, i, group_fronts[end - 1 - kk], cols, c0, c1)


@wp.kernel(**OWN_MODULE)
def fused_kernel(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
                 X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
                 inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32),
                 group_start: wp.array(dtype=wp.int32), group_fronts: wp.array(dtype=wp.int32), refactor: int,
                 cols: Columns, split: int):
    """Serial schedule: one thread per instance runs every front up (factoring if ``refactor``), then down;
    with ``split`` (no ``refactor``) one thread per (instance, column) (``dim = B x cols.n``)."""
    i, g, c0, c1 = _column_worker(wp.tid(), work.shape[0], 0, 1, split, cols.n)
    c1 = active_end(cols, i, c1)
    start = group_start[0]
    end = group_start[1]
    for k in range(start, end):
        _front_up(t, work, flags, X, S, inject, rhs_in, i, group_fronts[k], refactor, cols, c0, c1)
    for kk in range(end - start):
        _front_down(t, work, X, S, i, group_fronts[end - 1 - kk], cols, c0, c1)


@wp.func
def _zero_front_row(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, f: int, a: int):
    """The words of row ``a`` of front ``f``'s matrix that ``_add_front`` stores, set to zero."""
    ne = t.front_ne[f]
    n = ne + t.front_ns[f]
    d0 = t.front_d[f]
    for b in range(n):
        if a < ne or b >= ne:
            work[i, _front_offset(d0, ne, n, a, b)] = 0.0


@wp.func
def _add_source_matrix_row(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                           S: wp.array3d(dtype=wp.spatial_vector), i: int, f: int, s: int, a: int):
    """Row ``a`` of ``[[D, G], [G^T, C]] += E_s^T H_s E_s`` (``_add_source_matrix`` restricted to the entries
    whose target coordinates hold front column ``a``; every block ``E_a^T H_ab E_b`` computed directly, so a
    thread per row writes only its own words)."""
    ne = t.front_ne[f]
    n = ne + t.front_ns[f]
    d0 = t.front_d[f]
    for ea in range(t.src_entry[s], t.src_entry[s + 1]):
        p = a - t.entry_col[ea]
        if p >= 0 and p < t.entry_k[ea]:
            lo_a, rows_a, ka, col_a, chained_a, Ea = _entry(t, X, S, i, ea)
            for eb in range(t.src_entry[s], t.src_entry[s + 1]):
                lo_b, rows_b, kb, col_b, chained_b, Eb = _entry(t, X, S, i, eb)
                if chained_a and chained_b:  # row p of E_a^T H_ab, then its products with E_b's columns
                    v = wp.spatial_vector()
                    for c in range(rows_b):
                        w = float(0.0)
                        for r in range(rows_a):
                            w += Ea[r, p] * _h(t, work, i, s, lo_a + r, lo_b + c)
                        v[c] = w
                    for q in range(kb):
                        acc = float(0.0)
                        for c in range(rows_b):
                            acc += v[c] * Eb[c, q]
                        _add_front(work, i, d0, ne, n, a, col_b + q, acc)
                else:
                    for q in range(kb):
                        acc = _pair_value(t, work, i, s, lo_a, rows_a, chained_a, Ea, p, lo_b, rows_b, chained_b, Eb, q)
                        _add_front(work, i, d0, ne, n, a, col_b + q, acc)


@wp.func
def _add_source_rhs_row(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                        S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32),
                        rhs_in: wp.array2d(dtype=wp.float32), i: int, f: int, s: int, a: int, dr: int, dv: int):
    """Element ``a`` of ``[h; c] += E_s^T g_s`` (``_add_source_rhs`` restricted to front column ``a``)."""
    if t.src_g[s] < 0 and inject[s] < 0:
        return
    o = t.front_rhs[f] + dr + a
    for ea in range(t.src_entry[s], t.src_entry[s + 1]):
        p = a - t.entry_col[ea]
        if p >= 0 and p < t.entry_k[ea]:
            lo_a, rows_a, ka, col_a, chained_a, Ea = _entry(t, X, S, i, ea)
            work[i, o] = work[i, o] + _rhs_value(t, work, inject, rhs_in, i, s, lo_a, rows_a, chained_a, Ea, p, dr, dv)


@wp.kernel(**OWN_MODULE)
def gather_kernel(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                  S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32),
                  rhs_in: wp.array2d(dtype=wp.float32), group_fronts: wp.array(dtype=wp.int32), skip: wp.array(dtype=wp.int32),
                  first_front: int, n_fronts: int, n_rows: int, refactor: int, cols: Columns, split: int):
    """BLOCK schedules' gather: assemble the launch's ``n_fronts`` fronts ``group_fronts[first_front ..]`` from
    their sources (eq. 3; the matrix only if ``refactor``; every column's right-hand side). With ``n_rows > 0``
    a thread per (instance, front row) (``dim = B x n_rows x n_fronts``, ``n_rows`` the widest front's size),
    each writing only its row's words; with ``n_rows = 0`` a thread per (instance, front). With ``split`` (no
    ``refactor``) also a thread per column (``x cols.n``). Sources with ``skip[s] != 0`` are left out: the
    in-chain messages of ``Schedule.fused``, which its block adds once the previous link is factored.
    Instances vary fastest (coalesced), then rows."""
    tid = wp.tid()
    n_instances = work.shape[0]
    i = tid % n_instances
    rest = tid // n_instances
    a = int(-1)
    if n_rows > 0:
        a = rest % n_rows
        rest = rest // n_rows
    f = group_fronts[first_front + rest % n_fronts]
    c0 = int(0)
    c1 = cols.n
    if split != 0:
        c0 = rest // n_fronts
        c1 = c0 + 1
    c1 = active_end(cols, i, c1)
    if a < 0:
        if refactor != 0:
            _zero_front(t, work, i, f)
            for s in range(t.front_src[f], t.front_src[f + 1]):
                if skip[s] == 0:
                    _add_source_matrix(t, work, X, S, i, f, s)
        for c in range(c0, c1):
            dr = cols.dr[c]
            _zero_rhs(t, work, i, f, dr)
            for s in range(t.front_src[f], t.front_src[f + 1]):
                if skip[s] == 0:
                    _add_source_rhs(t, work, X, S, inject, rhs_in, i, f, s, dr, (cols.first + c) * cols.width)
    elif a < t.front_ne[f] + t.front_ns[f]:
        if refactor != 0:
            _zero_front_row(t, work, i, f, a)
            for s in range(t.front_src[f], t.front_src[f + 1]):
                if skip[s] == 0:
                    _add_source_matrix_row(t, work, X, S, i, f, s, a)
        for c in range(c0, c1):
            dr = cols.dr[c]
            work[i, t.front_rhs[f] + dr + a] = 0.0
            for s in range(t.front_src[f], t.front_src[f + 1]):
                if skip[s] == 0:
                    _add_source_rhs_row(t, work, X, S, inject, rhs_in, i, f, s, a, dr, (cols.first + c) * cols.width)
