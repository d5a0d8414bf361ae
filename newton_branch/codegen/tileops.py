"""Per-class tile operators of the BLOCK workers (``Schedule.cooperative``, ``Schedule.fused``), eqs. 4-5.

``tile_up(n_e, n_s, rows)`` is a cached factory of the ``wp.func`` that runs one front of class ``(n_e; n_s)``
on shared-memory tiles, its sizes closure constants (as MuJoCo Warp builds its tile Cholesky); the generated
BLOCK modules (``codegen.block``) call it. The front's ``D | G | C`` segments and right-hand side ``[h; c]``
load as tiles ``D`` (``n_e x n_e``), ``G`` (``n_e x n_s``), ``C`` (``n_s x n_s``), ``y``, ``m`` and factor in
place: ``tile_cholesky_inplace(D)``, ``tile_lower_solve_inplace(D, G)`` (``Z``), ``tile_matmul(Z^T, Z, C,
alpha=-1)`` (``M_f``), then per column ``y = L^-1 h``, ``m = c - Z^T y``; the pivot flag from ``L``'s diagonal.

``rows = 0`` is the plain factor; ``rows > 0`` the *split factor* of a class over the shared-memory budget
(``schedule.tile_layout``): a callee produces ``L``, ``Z``, ``y``, ``m`` from ``D | G`` alone, then callees
apply ``C <- C - Z^T Z`` over blocks of ``rows`` rows of ``C``. Warp allocates a function's shared tiles as a
stack frame on top of its caller's, so a kernel whose tiles live in callees needs only its widest step.
"""

import functools  # no ``from __future__ import annotations``: Warp reads the annotations as types

import warp as wp

from .fronts import Columns, FrontTables, _add_source_matrix, _add_source_rhs, active_end
from .lanes import block_barrier


@functools.cache
def _schur(ne: int, ns: int, rows: int):
    """Rows ``r .. r + rows`` of ``C <- C - Z^T Z`` (``r`` at run time) for class ``(n_e; n_s)``."""
    NE2, DG = ne * ne, ne * ne + ne * ns

    def schur(work: wp.array2d(dtype=wp.float32), i: int, d0: int, r: int):
        row = work[i]
        Zt = wp.tile_load(row, shape=wp.static(ne * ns), offset=d0 + NE2, storage="shared")
        Ct = wp.tile_load(row, shape=wp.static(rows * ns), offset=d0 + DG + r * ns, storage="shared")
        Z = wp.tile_reshape(Zt, shape=(ne, ns))
        Cr = wp.tile_reshape(Ct, shape=(rows, ns))
        wp.tile_matmul(wp.tile_transpose(wp.tile_view(Z, offset=(0, r), shape=(ne, rows))), Z, Cr, alpha=-1.0)
        wp.tile_store(row, Ct, offset=d0 + DG + r * ns)

    return wp.func(schur, name=f"tile_schur_{ne}_{ns}_{rows}")


@functools.cache
def _factor(ne: int, ns: int, schur_inside: bool):
    """``L | Z`` (and ``M_f`` when ``schur_inside``) in place, then every column's ``y | m``."""
    n, NE2, NENS, NS2 = ne + ns, ne * ne, ne * ns, ns * ns
    DG = NE2 + NENS
    FW = DG + NS2 if schur_inside else DG  # words of D | G (| C) loaded

    def factor(work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), i: int, f: int, d0: int, r0: int,
               refactor: int, cols: Columns):
        row = work[i]
        F = wp.tile_load(row, shape=wp.static(FW), offset=d0, storage="shared")
        D = wp.tile_reshape(wp.tile_view(F, offset=(0,), shape=(NE2,)), shape=(ne, ne))
        if wp.static(ns > 0):
            G = wp.tile_reshape(wp.tile_view(F, offset=(NE2,), shape=(NENS,)), shape=(ne, ns))
        if refactor != 0:
            wp.tile_cholesky_inplace(D)
            if wp.static(ns > 0):
                wp.tile_lower_solve_inplace(D, G)  # Z = L^-1 G
                if wp.static(schur_inside):
                    C = wp.tile_reshape(wp.tile_view(F, offset=(DG,), shape=(NS2,)), shape=(ns, ns))
                    wp.tile_matmul(wp.tile_transpose(G), G, C, alpha=-1.0)  # M_f = C - Z^T Z
            bad = int(0)
            for r in range(ne):
                if not (wp.tile_extract(D, r, r) > 0.0):
                    bad = 1
            flags[i, f] = bad
            wp.tile_store(row, F, offset=d0)
        # each column's right-hand side through the factors held in shared memory (rhs_tile columns per sweep)
        for c in range(active_end(cols, i, cols.n)):
            block_barrier()  # the previous column's store has read its tile
            h = wp.tile_load(row, shape=wp.static(n), offset=r0 + cols.dr[c], storage="shared")
            y = wp.tile_reshape(wp.tile_view(h, offset=(0,), shape=(ne,)), shape=(ne, 1))
            wp.tile_lower_solve_inplace(D, y)  # y = L^-1 h
            if wp.static(ns > 0):
                m = wp.tile_reshape(wp.tile_view(h, offset=(ne,), shape=(ns,)), shape=(ns, 1))
                wp.tile_matmul(wp.tile_transpose(G), y, m, alpha=-1.0)  # m_f = c - Z^T y
            wp.tile_store(row, h, offset=r0 + cols.dr[c])

    return wp.func(factor, name=f"tile_factor_{ne}_{ns}" + ("" if schur_inside else "_split"))


@functools.cache
def tile_up(ne: int, ns: int, rows: int = 0):
    """The tile operator of class ``(n_e; n_s)``: the plain factor (``rows = 0``) or the split factor
    with Schur row blocks of ``rows`` rows (see the module docstring). Signature:
    ``(work, flags, i, f, d0, r0, refactor, cols)``: instance ``i``, front ``f`` whose ``D | G | C``
    start at word ``d0`` and ``[h; c]`` at ``r0``; ``refactor = 0`` sweeps the stored ``L``, ``Z`` only."""
    if rows <= 0:
        return _factor(ne, ns, True)
    first = _factor(ne, ns, False)
    full, rem = divmod(ns, rows)
    schur, last = _schur(ne, ns, rows), _schur(ne, ns, max(rem, 1))

    def up(work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), i: int, f: int, d0: int, r0: int,
           refactor: int, cols: Columns):
        first(work, flags, i, f, d0, r0, refactor, cols)
        if refactor != 0:
            for b in range(full):
                block_barrier()  # the previous step's stores are visible, its tiles free
                schur(work, i, d0, b * rows)
            if wp.static(rem > 0):
                block_barrier()
                last(work, i, d0, full * rows)

    return wp.func(up, name=f"tile_up_{ne}_{ns}_split{rows}")


@wp.func
def chain_link(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
               S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32),
               i: int, f: int, s: int, lane: int, refactor: int, cols: Columns):
    """Before a chain link (``Schedule.fused``): the previous link's stores are visible, then lane 0 adds
    the in-chain message ``s`` (``-1``: none) to front ``f`` (every column's right-hand side); the tile
    factor reads it after the second barrier."""
    block_barrier()
    if s >= 0 and lane == 0:
        if refactor != 0:
            _add_source_matrix(t, work, X, S, i, f, s)
        for c in range(active_end(cols, i, cols.n)):
            _add_source_rhs(t, work, X, S, inject, rhs_in, i, f, s, cols.dr[c], (cols.first + c) * cols.width)
    block_barrier()
