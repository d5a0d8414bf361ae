"""The float64 oracle: the dense lifted system of a problem, formed without any plan, solved by numpy.

Given one instance's numbers — every source's slot quadratic ``(H_s, g_s)`` in its own coordinates
and the factors ``X_b``, ``S_b`` — the oracle builds, by forward recursion over each articulation,
the explicit Jacobian of every twist with respect to all unknowns, maps every source onto the
unknowns through its *original* entries, and sums ``H = sum A_s^T H_s A_s``, ``g = sum A_s^T g_s``.
It shares nothing with the planner but the block numbering, so a plan executed by any schedule
must reproduce its step ``z = -H^-1 g``.

Numbers are passed as:

* ``slot_H[s]`` (``w x w``) and ``slot_g[s]`` (``w``) for every original source ``s``;
* ``factor(kind, set_key, body, frame)`` returning ``X_b`` (6x6, ``kind == "X"``) or ``S_b``
  (``6 x d_b``, ``kind == "S"``) of a twist set; ``X`` is asked only for twist sets with a frame change.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..plan.symbolic import block_term_sources


@dataclass
class DenseSystem:
    """The dense lifted system of one instance.

    Attributes:
        H: ``(n, n)`` float64, over the unknown coordinates.
        g: ``(n,)`` float64.
        offset: Block id -> offset of its coordinates in ``H`` (unknown blocks only).
        twist_jacobian: Twist block id -> ``(6, n)`` Jacobian of the twist with respect to the unknowns.
    """

    H: np.ndarray
    g: np.ndarray
    offset: dict
    twist_jacobian: dict

    def step(self) -> np.ndarray:
        """``z = -H^-1 g`` (raises ``numpy.linalg.LinAlgError`` if H is not positive definite)."""
        L = np.linalg.cholesky(self.H)
        return -np.linalg.solve(L.T, np.linalg.solve(L, self.g))

    def is_positive_definite(self) -> bool:
        try:
            np.linalg.cholesky(self.H)
        except np.linalg.LinAlgError:
            return False
        return bool(np.all(np.isfinite(self.H)))

    def split_response(self, A: np.ndarray, blocks, weights: np.ndarray) -> np.ndarray:
        """``sum_k w_k y_k y_k^T`` (``k`` over the coordinates of ``blocks``, every unknown block once, in
        elimination order; ``weights`` in that order) with ``y = L^-1 P A^T``, ``L = chol(P H P^T)``: with
        unit weights ``A H^-1 A^T`` (``A``: ``(m, n)``, e.g. a twist Jacobian); with the joints children first,
        each joint's coordinates sum to its articulated-body term ``u_j^T D_j^-1 u_j``."""
        perm = np.concatenate([np.arange(self.offset[b], self.offset[b] + self._width[b]) for b in blocks])
        if sorted(perm.tolist()) != list(range(self.H.shape[0])):
            raise ValueError("DenseSystem.split_response: blocks must name every unknown block exactly once")
        L = np.linalg.cholesky(self.H[np.ix_(perm, perm)])
        Y = np.linalg.solve(L, A[:, perm].T)
        return Y.T @ (np.asarray(weights, dtype=np.float64)[:, None] * Y)

    def block(self, z: np.ndarray, blk: int) -> np.ndarray:
        """The part of a solution vector ``z`` on an unknown block, or a twist's value ``J_x z``."""
        if blk in self.twist_jacobian:
            return self.twist_jacobian[blk] @ z
        o = self.offset[blk]
        return z[o : o + self._width[blk]]


def dense_system(sym, slot_H, slot_g, factor) -> DenseSystem:
    """Form the dense lifted system of ``sym`` (a ``SymbolicProblem``) from one instance's numbers."""
    offset, widths = {}, {}
    n = 0
    for blk in range(sym.n_blocks):
        if sym.kinds[blk] != "twist" and sym.widths[blk]:
            offset[blk] = n
            widths[blk] = sym.widths[blk]
            n += sym.widths[blk]
    # Twist Jacobians by forward recursion (parents before children), independently of any plan.
    J = {}
    for r in sym.ranges.values():
        if r.set.kind != "twist":
            continue
        x = r.set
        robot = x.robot
        ur = sym.ranges[x.tangents_key]
        for t in range(r.n_frames):
            for b in reversed(robot.postorder):
                blk = r.base + t * r.n_elements + b
                Jb = np.zeros((6, n))
                p = robot.parent[b]
                if p >= 0:
                    Jp = J[r.base + t * r.n_elements + p]
                    Jb += (factor("X", x.key, b, t) @ Jp) if x.has_frame_change else Jp
                d = robot.dof_width[b]
                if d:
                    ub = ur.base + t * ur.n_elements + b
                    Jb[:, offset[ub] : offset[ub] + d] += factor("S", x.key, b, t)
                J[blk] = Jb
    H = np.zeros((n, n))
    g = np.zeros(n)
    for s in range(sym.n_sources):
        w = sym.src_width[s]
        A = np.zeros((w, n))
        for lo, hi, blk, c0, c1, _ in sym.src_entries[s]:
            if blk in J:
                A[lo:hi] += J[blk][c0:c1]
            else:
                o = offset[blk]
                A[lo:hi, o + c0 : o + c1] += np.eye(c1 - c0)
        Hs = np.asarray(slot_H[s], dtype=np.float64)
        H += A.T @ Hs @ A
        g += A.T @ np.asarray(slot_g[s], dtype=np.float64)
    system = DenseSystem(H, g, offset, J)
    system._width = widths
    return system


def _host(array) -> np.ndarray:
    return array.numpy() if hasattr(array, "numpy") else np.asarray(array)


def of_solver(solver, instance: int) -> DenseSystem:
    """The dense system of one instance of a compiled solver after ``linearize()``.

    Residual slots are read from the solver's workspace; damping, quadratic and coupling coefficients come from
    the bound problem's own arrays (``solver.problem``) and the factors ``X_b``, ``S_b`` from the twist set's arrays, so the
    solver's coefficient gathering, recipes and front kernels are all checked against it.
    """
    from ..problem.terms import Coupling, Damping, Quadratic

    plan, ws = solver.plan, solver.workspace
    sym = solver.symbolic
    work = solver.work.numpy()[instance].astype(np.float64)
    H, g = [None] * sym.n_sources, [None] * sym.n_sources
    for (start, end), bound in zip(sym.term_sources, solver.problem.terms):
        term = bound.term
        for k, s in enumerate(range(start, end)):
            w = sym.src_width[s]
            if isinstance(term, Damping):
                H[s], g[s] = np.diag(_damping_diagonal(term, solver.B, instance, k, w)), np.zeros(w)
            elif isinstance(term, Quadratic):
                H[s], g[s] = _quadratic_block(term, solver.B, instance, k, w), np.zeros(w)
            elif isinstance(term, Coupling):
                H[s], g[s] = _coupling_block(term, instance, k), np.zeros(w)
            else:
                o = ws.slots + plan.layout.slot_offset[s]
                H[s] = work[o : o + w * w].reshape(w, w)
                g[s] = work[o + w * w : o + w * w + w]
    x = solver.twists
    S = _host(x.S).reshape(solver.B, x.n_frames, x.robot.n_dofs, 6) if x is not None else None
    X = _host(x.X).reshape(solver.B, x.n_frames, x.robot.n_bodies, 6, 6) if x is not None and x.X is not None else None

    def factor(kind, key, body, frame):
        if kind == "X":
            return X[instance, frame, body].astype(np.float64)
        s0 = x.robot.dof_start[body]
        return S[instance, frame, s0 : s0 + x.robot.dof_width[body]].T.astype(np.float64)

    return dense_system(sym, H, g, factor)


def _damping_diagonal(term, B: int, instance: int, k: int, w: int) -> np.ndarray:
    from ..problem.terms import PerInstance

    if isinstance(term.weight, PerInstance):
        return np.full(w, float(_host(term.weight.values)[instance]))
    arr = np.asarray(_host(term.weight), dtype=np.float64)
    if arr.ndim == 0:
        return np.full(w, float(arr))
    sources, _ = block_term_sources(term.blocks)
    fi, _, coords = sources[k]
    framed = term.blocks.has_frame_axis
    if arr.ndim == 1:
        row = arr
    elif arr.ndim == 2:
        row = arr[fi] if framed else arr[instance]
    else:
        row = arr[instance, fi]
    vals = row[coords]
    return vals if len(vals) == w else np.full(w, vals[0])


def _coupling_block(term, instance: int, k: int) -> np.ndarray:
    """``[[0, C_k], [C_k^T, 0]]`` of pair ``k`` (frame-major over ``term.a``), ``C`` read as the bound
    array's leading shape says (``problem.matrix_layouts``)."""
    from ..problem.problem import matrix_layouts

    a = term.a
    C = np.asarray(_host(term.C), dtype=np.float64)
    wa, wb = a.owner.element_width(a.elements[0]), term.b.owner.element_width(term.b.elements[0])
    Bv, Tv, Ev = matrix_layouts(a, a.has_frame_axis or term.b.has_frame_axis)[C.shape[:-2]]
    E = len(a.elements)
    fi, e = divmod(k, E)
    Ck = C.reshape(Bv, Tv, Ev, wa, wb)[instance if Bv > 1 else 0, fi if Tv > 1 else 0, e if Ev > 1 else 0]
    out = np.zeros((wa + wb, wa + wb))
    out[:wa, wa:] = Ck
    out[wa:, :wa] = Ck.T
    return out


def _quadratic_block(term, B: int, instance: int, k: int, w: int) -> np.ndarray:
    """Block ``k``'s matrix of a quadratic term, read through the layout its leading shape says
    (``problem.matrix_layouts``)."""
    from ..problem.problem import matrix_layouts

    M = np.asarray(_host(term.M), dtype=np.float64)
    sources, _ = block_term_sources(term.blocks)
    fi, e, _ = sources[k]
    Bv, Tv, Ev = matrix_layouts(term.blocks, term.blocks.has_frame_axis)[M.shape[:-2]]
    return M.reshape(Bv, Tv, Ev, w, w)[instance if Bv > 1 else 0, fi if Tv > 1 else 0, e if Ev > 1 else 0]
