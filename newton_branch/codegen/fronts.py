"""Front operators (eqs. 3-6) as Warp functions driven by host-built tables, shared by every worker kind.

A front is assembled from its sources through their recipes (eq. 3), factored ``L = chol(D)``, ``Z = L^-1 G``,
``M_f = C - Z^T Z`` in place over ``D | G | C`` (eq. 4), swept up ``y = L^-1 h``, ``m_f = c - Z^T y`` in place
over its right-hand side (eq. 5), and down ``e = -L^-T (y + Z s)`` with the twist recoveries attached to it
(eq. 6; none for a dofs-only solver, ``br.compile(..., resolve=False)``: its recovery tables are empty).
Without ``refactor`` only the right-hand sides are re-assembled (with a response ``A^T v`` injected into the
sources that carry it) and swept through the existing factors. All structure comes from ``FrontTables``
(``codegen.tables``): the functions never decide it. A non-positive pivot sets ``flags[instance, front] = 1``
and the run goes on. The kernels that call them: ``codegen.thread`` (THREAD), ``lanes`` (LANES), ``block`` and
``tileops`` (BLOCK), ``specialized`` (plan-specialised).

Storage per instance is one row of ``work`` (float32); offsets in the tables are absolute within it.
"""

from __future__ import annotations

import warp as wp

from ..schedule import FRONT_BLOCK_DIM  # threads per block of every THREAD front kernel

# forward-only kernels: no adjoint code to compile
OPTIONS = {"enable_backward": False, "block_dim": FRONT_BLOCK_DIM}
wp.set_module_options(OPTIONS)
# each kernel in its own Warp module, so a schedule compiles only the kernels it launches (a BLOCK schedule:
# gather and down, not the THREAD upward sweeps; docs/decisions.md, "The compile-time model")
OWN_MODULE = {"module": "unique", "module_options": OPTIONS}

SOURCE_SLOT = 0  # H (w x w) and g (w) stored contiguously
SOURCE_MESSAGE = 1  # H is a child's C segment, g its right-hand side's separator part
SOURCE_DIAGONAL = 2  # H = diag(w values), g = 0
SOURCE_MATRIX = 3  # H (w x w), g = 0

FACTOR_X = 0
FACTOR_S = 1


@wp.struct
class FrontTables:
    """Host-built tables of one plan (see ``codegen.tables.build_tables`` for the layout)."""

    front_d: wp.array(dtype=wp.int32)  # offset of D; G follows (n_e x n_s), then C (n_s x n_s)
    front_ne: wp.array(dtype=wp.int32)
    front_ns: wp.array(dtype=wp.int32)
    front_rhs: wp.array(dtype=wp.int32)  # offset of [h; c]
    front_src: wp.array(dtype=wp.int32)  # sources of front f: front_src[f] .. front_src[f + 1]
    front_sol: wp.array(dtype=wp.int32)  # offset of the solution of V (contiguous)
    front_sep: wp.array(dtype=wp.int32)  # separator coordinates: front_sep[f] .. front_sep[f + 1]
    front_rec: wp.array(dtype=wp.int32)  # recoveries: front_rec[f] .. front_rec[f + 1]
    src_kind: wp.array(dtype=wp.int32)
    src_w: wp.array(dtype=wp.int32)
    src_h: wp.array(dtype=wp.int32)
    src_g: wp.array(dtype=wp.int32)
    src_entry: wp.array(dtype=wp.int32)  # entries of source s: src_entry[s] .. src_entry[s + 1]
    entry_lo: wp.array(dtype=wp.int32)
    entry_hi: wp.array(dtype=wp.int32)
    entry_col: wp.array(dtype=wp.int32)  # first front column of the target coordinates
    entry_k: wp.array(dtype=wp.int32)  # target coordinates
    entry_chain: wp.array(dtype=wp.int32)  # -1: identity
    entry_frame: wp.array(dtype=wp.int32)
    chain_start: wp.array(dtype=wp.int32)  # factors of chain c: chain_start[c] .. chain_start[c + 1]
    factor_kind: wp.array(dtype=wp.int32)
    factor_body: wp.array(dtype=wp.int32)
    factor_dof: wp.array(dtype=wp.int32)  # first dof of S_b
    factor_d: wp.array(dtype=wp.int32)
    sep_off: wp.array(dtype=wp.int32)  # solution offset of every separator coordinate (-1: zero)
    rec_twist: wp.array(dtype=wp.int32)  # solution offset of the recovered twist (6 words)
    rec_parent: wp.array(dtype=wp.int32)  # parent twist's offset, -1: world
    rec_tangent: wp.array(dtype=wp.int32)  # joint solution offset, -1: fixed joint
    rec_body: wp.array(dtype=wp.int32)
    rec_frame: wp.array(dtype=wp.int32)
    rec_dof: wp.array(dtype=wp.int32)
    rec_d: wp.array(dtype=wp.int32)
    has_x: wp.int32


@wp.struct
class Columns:
    """The right-hand-side columns one sweep solves (``br.compile(rhs_tile=)``): column ``c < n`` keeps
    its right-hand-side slabs ``dr[c]`` words and its solutions ``ds[c]`` words after column 0's (its
    own slab of the workspace; ``dr[0] = ds[0] = 0``), and reads its injected ``A^T v`` from
    ``(first + c) * width`` words into the instance's row of ``rhs_in``. The factors are shared."""

    n: wp.int32
    first: wp.int32
    width: wp.int32
    dr: wp.array(dtype=wp.int32)
    ds: wp.array(dtype=wp.int32)
    active: wp.array(dtype=wp.int32)  # (B,): instance i sweeps its columns first + c < active[i] only


@wp.func
def active_end(cols: Columns, i: int, c1: int) -> int:
    """``c1`` clipped to instance ``i``'s active columns (``Solver.solve(active_columns=)``): the sweeps skip
    the rest, whose slabs and solutions keep what they held."""
    return wp.min(c1, cols.active[i] - cols.first)


@wp.func
def _factor_matrix(t: FrontTables, X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
                   i: int, frame: int, k: int) -> wp.spatial_matrix:
    """Factor ``k`` of a chain as a 6x6 matrix (``S_b`` padded with zero columns)."""
    b = t.factor_body[k]
    if t.factor_kind[k] == FACTOR_X:
        return X[i, frame, b]
    F = wp.spatial_matrix()
    for j in range(t.factor_d[k]):
        col = S[i, frame, t.factor_dof[k] + j]
        for r in range(6):
            F[r, j] = col[r]
    return F


@wp.func
def _chain_matrix(t: FrontTables, X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
                  i: int, e: int) -> wp.spatial_matrix:
    """``E = F_1 F_2 ... F_k`` of entry ``e`` (6 x k, padded)."""
    c = t.entry_chain[e]
    frame = t.entry_frame[e]
    E = wp.identity(n=6, dtype=wp.float32)
    for k in range(t.chain_start[c], t.chain_start[c + 1]):
        E = E @ _factor_matrix(t, X, S, i, frame, k)
    return E


@wp.func
def _entry(t: FrontTables, X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector), i: int, e: int):
    """Entry ``e``: first slot row, slot rows, target coordinates, first front column, chained?, ``E``."""
    E = wp.identity(n=6, dtype=wp.float32)
    chained = t.entry_chain[e] >= 0
    if chained:
        E = _chain_matrix(t, X, S, i, e)
    return t.entry_lo[e], t.entry_hi[e] - t.entry_lo[e], t.entry_k[e], t.entry_col[e], chained, E


@wp.func
def _h(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, s: int, r: int, c: int) -> float:
    """Entry ``(r, c)`` of source ``s``'s quadratic."""
    kind = t.src_kind[s]
    if kind == SOURCE_DIAGONAL:
        if r == c:
            return work[i, t.src_h[s] + r]
        return 0.0
    return work[i, t.src_h[s] + r * t.src_w[s] + c]


@wp.func
def _zero_front(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, f: int):
    """``D | G | C`` of front ``f`` set to zero."""
    ne = t.front_ne[f]
    ns = t.front_ns[f]
    d0 = t.front_d[f]
    for a in range(ne * ne + ne * ns + ns * ns):
        work[i, d0 + a] = 0.0


@wp.func
def _zero_rhs(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, f: int, dr: int):
    """The right-hand side ``[h; c]`` of front ``f`` (in the column ``dr`` words on) set to zero."""
    r0 = t.front_rhs[f] + dr
    for a in range(t.front_ne[f] + t.front_ns[f]):
        work[i, r0 + a] = 0.0


@wp.func
def _pair_value(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, s: int, lo_a: int, rows_a: int, chained_a: bool,
                Ea: wp.spatial_matrix, p: int, lo_b: int, rows_b: int, chained_b: bool, Eb: wp.spatial_matrix, q: int) -> float:
    """Element ``(p, q)`` of ``E_a^T H_ab E_b`` of source ``s`` for an entry pair of which at most one is
    chained (the other's ``E`` is the identity on its slot rows)."""
    acc = float(0.0)
    if chained_a:
        for r in range(rows_a):
            acc += Ea[r, p] * _h(t, work, i, s, lo_a + r, lo_b + q)
    elif chained_b:
        for c in range(rows_b):
            acc += _h(t, work, i, s, lo_a + p, lo_b + c) * Eb[c, q]
    else:
        acc = _h(t, work, i, s, lo_a + p, lo_b + q)
    return acc


@wp.func
def _add_source_matrix(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                       S: wp.array3d(dtype=wp.spatial_vector), i: int, f: int, s: int):
    """``[[D, G], [G^T, C]] += E_s^T H_s E_s`` for source ``s`` of front ``f`` (one term of eq. 3)."""
    ne = t.front_ne[f]
    n = ne + t.front_ns[f]
    d0 = t.front_d[f]
    for ea in range(t.src_entry[s], t.src_entry[s + 1]):
        lo_a, rows_a, ka, col_a, chained_a, Ea = _entry(t, X, S, i, ea)
        for eb in range(t.src_entry[s], t.src_entry[s + 1]):
            if chained_a and t.entry_chain[eb] >= 0 and eb < ea:
                continue  # added with pair (eb, ea) as its transpose (H is symmetric): each chain once per pair
            lo_b, rows_b, kb, col_b, chained_b, Eb = _entry(t, X, S, i, eb)
            if chained_a and chained_b:  # twist x twist: E_a^T H_ab E_b with 6x6 register products
                Hab = wp.spatial_matrix()
                for r in range(rows_a):
                    for c in range(rows_b):
                        Hab[r, c] = _h(t, work, i, s, lo_a + r, lo_b + c)
                Mab = wp.transpose(Ea) @ Hab @ Eb
                for p in range(ka):
                    for q in range(kb):
                        _add_front(work, i, d0, ne, n, col_a + p, col_b + q, Mab[p, q])
                        if eb > ea:
                            _add_front(work, i, d0, ne, n, col_b + q, col_a + p, Mab[p, q])
                continue
            for p in range(ka):
                for q in range(kb):
                    acc = _pair_value(t, work, i, s, lo_a, rows_a, chained_a, Ea, p, lo_b, rows_b, chained_b, Eb, q)
                    _add_front(work, i, d0, ne, n, col_a + p, col_b + q, acc)


@wp.func
def _assemble_matrix(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                     S: wp.array3d(dtype=wp.spatial_vector), i: int, f: int):
    """``[[D, G], [G^T, C]] = sum_s E_s^T H_s E_s`` over the front's sources (eq. 3)."""
    _zero_front(t, work, i, f)
    for s in range(t.front_src[f], t.front_src[f + 1]):
        _add_source_matrix(t, work, X, S, i, f, s)


@wp.func
def _g(t: FrontTables, work: wp.array2d(dtype=wp.float32), inject: wp.array(dtype=wp.int32),
       rhs_in: wp.array2d(dtype=wp.float32), i: int, s: int, r: int, dr: int, dv: int) -> float:
    """Row ``r`` of source ``s``'s linear term, plus the response right-hand side injected into it, for
    the column whose slabs are ``dr`` words on (a child's message lives there; a residual's ``J~^T r~``
    is every column's) and whose injected values are ``dv`` words into ``rhs_in``'s row."""
    v = float(0.0)
    if t.src_g[s] >= 0:
        v = work[i, t.src_g[s] + wp.where(t.src_kind[s] == SOURCE_MESSAGE, dr, 0) + r]
    if inject[s] >= 0:
        v += rhs_in[i, inject[s] + dv + r]
    return v


@wp.func
def _add_source_rhs(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                    S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32),
                    rhs_in: wp.array2d(dtype=wp.float32), i: int, f: int, s: int, dr: int, dv: int):
    """``[h; c] += E_s^T g_s`` for source ``s`` of front ``f``, with ``A^T v`` injected if it carries it
    (one column: see ``_g``)."""
    if t.src_g[s] < 0 and inject[s] < 0:
        return
    r0 = t.front_rhs[f] + dr
    for ea in range(t.src_entry[s], t.src_entry[s + 1]):
        lo_a, rows_a, ka, col_a, chained_a, Ea = _entry(t, X, S, i, ea)
        for p in range(ka):
            _add_rhs(work, i, r0, col_a + p, _rhs_value(t, work, inject, rhs_in, i, s, lo_a, rows_a, chained_a, Ea, p, dr, dv))


@wp.func
def _rhs_value(t: FrontTables, work: wp.array2d(dtype=wp.float32), inject: wp.array(dtype=wp.int32),
               rhs_in: wp.array2d(dtype=wp.float32), i: int, s: int, lo_a: int, rows_a: int, chained_a: bool,
               Ea: wp.spatial_matrix, p: int, dr: int, dv: int) -> float:
    """Element ``p`` of ``E_a^T g_s`` for one entry of source ``s`` (one column: see ``_g``)."""
    acc = float(0.0)
    if chained_a:
        for r in range(rows_a):
            acc += Ea[r, p] * _g(t, work, inject, rhs_in, i, s, lo_a + r, dr, dv)
    else:
        acc = _g(t, work, inject, rhs_in, i, s, lo_a + p, dr, dv)
    return acc


@wp.func
def _assemble_rhs(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                  S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32),
                  rhs_in: wp.array2d(dtype=wp.float32), i: int, f: int, dr: int, dv: int):
    """``[h; c] = sum_s E_s^T g_s`` (eq. 3), with ``A^T v`` injected into the sources that carry it (one column)."""
    _zero_rhs(t, work, i, f, dr)
    for s in range(t.front_src[f], t.front_src[f + 1]):
        _add_source_rhs(t, work, X, S, inject, rhs_in, i, f, s, dr, dv)


@wp.func
def _front_offset(d0: int, ne: int, n: int, a: int, b: int) -> int:
    """Offset of element (a, b) of the front matrix in the D | G | C segments (row-major each)."""
    ns = n - ne
    if a < ne and b < ne:
        return d0 + a * ne + b
    if a < ne:
        return d0 + ne * ne + a * ns + (b - ne)
    if b < ne:  # G^T: store into G
        return d0 + ne * ne + b * ns + (a - ne)
    return d0 + ne * ne + ne * ns + (a - ne) * ns + (b - ne)


@wp.func
def _add_front(work: wp.array2d(dtype=wp.float32), i: int, d0: int, ne: int, n: int, a: int, b: int, v: float):
    # G is stored once: take the upper block (a < ne <= b), skip its transpose
    if a >= ne and b < ne:
        return
    o = _front_offset(d0, ne, n, a, b)
    work[i, o] = work[i, o] + v


@wp.func
def _add_rhs(work: wp.array2d(dtype=wp.float32), i: int, r0: int, a: int, v: float):
    work[i, r0 + a] = work[i, r0 + a] + v


@wp.func
def _factor(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), i: int, f: int):
    """``L = chol(D)``, ``Z = L^-1 G``, ``M_f = C - Z^T Z`` in place (eq. 4); flag a non-positive pivot."""
    ne = t.front_ne[f]
    ns = t.front_ns[f]
    d0 = t.front_d[f]
    g0 = d0 + ne * ne
    c0 = g0 + ne * ns
    flags[i, f] = 0
    # L = chol(D), lower triangle in place (row-major)
    for j in range(ne):
        piv = work[i, d0 + j * ne + j]
        for k in range(j):
            piv -= work[i, d0 + j * ne + k] * work[i, d0 + j * ne + k]
        if not (piv > 0.0):
            flags[i, f] = 1
        ljj = wp.sqrt(piv)
        work[i, d0 + j * ne + j] = ljj
        for r in range(j + 1, ne):
            v = work[i, d0 + r * ne + j]
            for k in range(j):
                v -= work[i, d0 + r * ne + k] * work[i, d0 + j * ne + k]
            work[i, d0 + r * ne + j] = v / ljj
    # Z = L^-1 G (column by column of G, forward substitution over rows)
    for c in range(ns):
        for r in range(ne):
            v = work[i, g0 + r * ns + c]
            for k in range(r):
                v -= work[i, d0 + r * ne + k] * work[i, g0 + k * ns + c]
            work[i, g0 + r * ns + c] = v / work[i, d0 + r * ne + r]
    # M_f = C - Z^T Z
    for a in range(ns):
        for b in range(ns):
            v = work[i, c0 + a * ns + b]
            for k in range(ne):
                v -= work[i, g0 + k * ns + a] * work[i, g0 + k * ns + b]
            work[i, c0 + a * ns + b] = v


@wp.func
def _up(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, f: int, dr: int):
    """Upward sweep (eq. 5): ``y = L^-1 h``, ``m_f = c - Z^T y`` in place over ``[h; c]`` (the column ``dr`` words on)."""
    ne = t.front_ne[f]
    ns = t.front_ns[f]
    d0 = t.front_d[f]
    g0 = d0 + ne * ne
    r0 = t.front_rhs[f] + dr
    for r in range(ne):
        v = work[i, r0 + r]
        for k in range(r):
            v -= work[i, d0 + r * ne + k] * work[i, r0 + k]
        work[i, r0 + r] = v / work[i, d0 + r * ne + r]
    for a in range(ns):
        v = work[i, r0 + ne + a]
        for k in range(ne):
            v -= work[i, g0 + k * ns + a] * work[i, r0 + k]
        work[i, r0 + ne + a] = v


@wp.func
def _separator_value(t: FrontTables, work: wp.array2d(dtype=wp.float32), i: int, k: int, ds: int) -> float:
    o = t.sep_off[k]
    if o < 0:
        return 0.0
    return work[i, o + ds]


@wp.func
def _down(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
          S: wp.array3d(dtype=wp.spatial_vector), i: int, f: int, dr: int, ds: int):
    """Downward sweep (eq. 6) of one column (slabs ``dr``, solutions ``ds`` words on): ``e = -L^-T (y + Z s)``
    and the front's twist recoveries ``x = X x_parent + S u``."""
    ne = t.front_ne[f]
    ns = t.front_ns[f]
    d0 = t.front_d[f]
    g0 = d0 + ne * ne
    r0 = t.front_rhs[f] + dr
    sol = t.front_sol[f] + ds
    s0 = t.front_sep[f]
    # t = y + Z s, then e = -L^-T t (back substitution), written to the solution of V
    for r in range(ne):
        v = work[i, r0 + r]
        for c in range(ns):
            v += work[i, g0 + r * ns + c] * _separator_value(t, work, i, s0 + c, ds)
        work[i, sol + r] = v
    for jj in range(ne):
        j = ne - 1 - jj
        v = work[i, sol + j]
        for k in range(j + 1, ne):
            v -= work[i, d0 + k * ne + j] * work[i, sol + k]
        work[i, sol + j] = v / work[i, d0 + j * ne + j]
    for r in range(ne):
        work[i, sol + r] = -work[i, sol + r]
    # recoveries: x = X x_parent + S u
    for k in range(t.front_rec[f], t.front_rec[f + 1]):
        x = wp.spatial_vector()
        p = t.rec_parent[k]
        b = t.rec_body[k]
        frame = t.rec_frame[k]
        if p >= 0:
            xp = wp.spatial_vector()
            for r in range(6):
                xp[r] = work[i, p + ds + r]
            if t.has_x != 0:
                x = X[i, frame, b] * xp
            else:
                x = xp
        u = t.rec_tangent[k]
        if u >= 0:
            for j in range(t.rec_d[k]):
                x = x + S[i, frame, t.rec_dof[k] + j] * work[i, u + ds + j]
        for r in range(6):
            work[i, t.rec_twist[k] + ds + r] = x[r]


@wp.func
def _front_up(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
              X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector),
              inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32), i: int, f: int, refactor: int,
              cols: Columns, c0: int, c1: int):
    """Front ``f`` up: assembled and factored (if ``refactor``), then the right-hand sides of columns
    ``c0 .. c1 - 1`` assembled and swept up through the factors."""
    if refactor != 0:
        _assemble_matrix(t, work, X, S, i, f)
        _factor(t, work, flags, i, f)
    for c in range(c0, c1):
        _assemble_rhs(t, work, X, S, inject, rhs_in, i, f, cols.dr[c], (cols.first + c) * cols.width)
        _up(t, work, i, f, cols.dr[c])


@wp.func
def _front_down(t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix),
                S: wp.array3d(dtype=wp.spatial_vector), i: int, f: int, cols: Columns, c0: int, c1: int):
    """Front ``f`` down for columns ``c0 .. c1 - 1`` in turn (see ``_down``)."""
    for c in range(c0, c1):
        _down(t, work, X, S, i, f, cols.dr[c], cols.ds[c])
