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
        ur = sym.ranges[x.tangents.key]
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
