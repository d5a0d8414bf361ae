"""Per-class register operators of the plan-specialised THREAD and LANES kernels (eqs. 4-6).

Each operator depends only on its front class's sizes ``(n_e; n_s)``, so it is a cached factory of
``wp.func``s with the sizes as closure constants (as MuJoCo Warp builds its tile Cholesky), shared by
every plan and every generated module; only the plan-unrolled front code is emitted as text
(``codegen.specialized``). Loops have literal bounds; the generated modules keep them loops
(``max_unroll`` 1) for the C++/CUDA compiler to unroll. A front lives in a register matrix ``A``
(``n x n``, ``n = n_e + n_s``) and right-hand side ``h`` (``n``); ``L | Z`` and ``y`` are stored in
the workspace (row-major ``n_e x n_e`` and ``n_e x n_s``) for the downward sweep and later solves.
"""

import functools  # no ``from __future__ import annotations``: Warp reads the annotations as types
from types import SimpleNamespace

import warp as wp


@functools.cache
def matrix(n: int):
    """The ``n x n`` float32 register matrix type."""
    return wp.types.matrix(shape=(n, n), dtype=wp.float32)


@functools.cache
def vector(n: int):
    """The length-``n`` float32 register vector type."""
    return wp.types.vector(length=n, dtype=wp.float32)


@wp.func
def motion_subspace_padded(S: wp.array3d(dtype=wp.spatial_vector), i: int, fr: int, dof: int, d: int) -> wp.spatial_matrix:
    """``S_b`` as a 6x6 matrix (``d`` columns, zero padded)."""
    F = wp.spatial_matrix()
    for j in range(d):
        col = S[i, fr, dof + j]
        for r in range(6):
            F[r, j] = col[r]
    return F


@functools.cache
def motion_subspace(d: int):
    """``S_b`` of a ``d``-dof joint at its exact shape, ``6 x d`` (``d = 6``: a ``wp.spatial_matrix``)."""
    T = wp.spatial_matrix if d == 6 else wp.types.matrix(shape=(6, d), dtype=wp.float32)

    def subspace(S: wp.array3d(dtype=wp.spatial_vector), i: int, fr: int, dof: int) -> T:
        F = T()
        for j in range(d):
            col = S[i, fr, dof + j]
            for r in range(6):
                F[r, j] = col[r]
        return F

    return wp.func(subspace, name=f"motion_subspace_{d}")


@functools.cache
def front_ops(ne: int, ns: int) -> SimpleNamespace:
    """The register operators of class ``(n_e; n_s)``: ``factor``, ``up``, ``store``, ``load``, ``down``
    and (``n_s > 0``) ``message``; see each one's docstring."""
    n = ne + ns
    M, V, Ve = matrix(n), vector(n), vector(ne)
    tag = f"{ne}_{ns}"

    def factor(A: M):
        """``L = chol(D)``, ``Z = L^-1 G``, ``C - Z^T Z`` in place; returns ``(A, 1 if a pivot was not positive)``."""
        bad = int(0)
        for j in range(ne):
            piv = A[j, j]
            for k in range(j):
                piv -= A[j, k] * A[j, k]
            if not (piv > 0.0):
                bad = 1
            ljj = wp.sqrt(piv)
            A[j, j] = ljj
            for r in range(j + 1, ne):
                v = A[r, j]
                for k in range(j):
                    v -= A[r, k] * A[j, k]
                A[r, j] = v / ljj
        for c in range(ns):
            for r in range(ne):
                v = A[r, ne + c]
                for k in range(r):
                    v -= A[r, k] * A[k, ne + c]
                A[r, ne + c] = v / A[r, r]
        for a in range(ns):
            for b in range(ns):
                v = A[ne + a, ne + b]
                for k in range(ne):
                    v -= A[k, ne + a] * A[k, ne + b]
                A[ne + a, ne + b] = v
        return A, bad

    def up(A: M, h: V):
        """``y = L^-1 h``, ``m = c - Z^T y`` in place over ``[h; c]`` (eq. 5)."""
        for r in range(ne):
            v = h[r]
            for k in range(r):
                v -= A[r, k] * h[k]
            h[r] = v / A[r, r]
        for a in range(ns):
            v = h[ne + a]
            for k in range(ne):
                v -= A[k, ne + a] * h[k]
            h[ne + a] = v
        return h

    def store(work: wp.array2d(dtype=wp.float32), i: int, d0: int, A: M, r0: int, h: V):
        """Write ``L`` (lower, row-major ``n_e x n_e``), ``Z`` (``n_e x n_s``) and ``y`` (``n_e``) to the workspace."""
        for r in range(ne):
            for k in range(r + 1):
                work[i, d0 + r * ne + k] = A[r, k]
            work[i, r0 + r] = h[r]
            for k in range(ns):
                work[i, d0 + ne * ne + r * ns + k] = A[r, ne + k]

    def load(work: wp.array2d(dtype=wp.float32), i: int, d0: int):
        """``L`` and ``Z`` of a stored factorization as a register front."""
        A = M()
        for r in range(ne):
            for k in range(r + 1):
                A[r, k] = work[i, d0 + r * ne + k]
            for k in range(ns):
                A[r, ne + k] = work[i, d0 + ne * ne + r * ns + k]
        return A

    def back(A: M, e: Ve):
        """``-L^-T e`` (the back substitution of eq. 6) from a stored factorization in registers."""
        for jj in range(ne):
            j = ne - 1 - jj
            v = e[j]
            for k in range(j + 1, ne):
                v -= A[k, j] * e[k]
            e[j] = v / A[j, j]
        return -e

    back_ne = wp.func(back, name=f"front_back_{tag}")
    ops = {"factor": factor, "up": up, "store": store, "load": load}
    if ns:
        Vs, Ms = vector(ns), matrix(ns)

        def down(A: M, y: Ve, s: Vs):
            """``e = -L^-T (y + Z s)`` (eq. 6) from a stored factorization in registers (``load``)."""
            e = Ve()
            for r in range(ne):
                v = y[r]
                for k in range(ns):
                    v += A[r, ne + k] * s[k]
                e[r] = v
            return back_ne(A, e)

        def message(A: M, h: V):
            """The front's message ``(M_f, m_f)``: the Schur complement and its right-hand side."""
            Mf = Ms()
            m = Vs()
            for a in range(ns):
                m[a] = h[ne + a]
                for b in range(ns):
                    Mf[a, b] = A[ne + a, ne + b]
            return Mf, m

        ops.update(down=down, message=message)
    else:

        def down(A: M, y: Ve):
            """``e = -L^-T y`` (eq. 6; no separator) from a stored factorization in registers (``load``)."""
            return back_ne(A, y)

        ops["down"] = down
    return SimpleNamespace(**{name: wp.func(fn, name=f"front_{name}_{tag}") for name, fn in ops.items()})
