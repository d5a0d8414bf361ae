"""Float64 numpy execution of a plan: the reference every generated schedule is compared with.

Runs the front program of a ``Plan`` on one instance's numbers (see ``oracle`` for how they are
passed), in elimination order, with the operators of the paper's eqs. (3)-(6):

* assemble ``[[D, G], [G^T, C]] = sum_s E_s^T H_s E_s`` and ``[h; c] = sum_s E_s^T g_s`` over the
  front's sources through their recipes (children's messages included);
* factor ``L = chol(D)``, ``Z = L^-1 G``, ``M_f = C - Z^T Z``; upward ``y = L^-1 h``, ``m_f = c - Z^T y``;
* downward, in reverse order: ``e = -L^-T (y + Z s)`` and the twist recoveries attached to the front.

A non-positive pivot sets the front's flag and the run continues (its results are NaN), as the
generated kernels do.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ReferenceResult:
    """Solution of one instance.

    Attributes:
        blocks: Block id -> solution (unknown blocks) or recovered value (twists).
        failed: Front indices whose pivot was not positive.
    """

    blocks: dict = field(default_factory=dict)
    failed: list = field(default_factory=list)


def chain_matrix(plan, chain: int, frame: int, factor) -> np.ndarray:
    """``E = F_1 F_2 ... F_k`` of a chain at a frame (6 rows)."""
    factors = plan.chain_factors(chain)
    E = None
    for kind, key, body in factors:
        F = factor(kind, key, body, frame)
        E = F if E is None else E @ F
    return E


def _cholesky(D: np.ndarray):
    """Lower Cholesky factor, or ``None`` at a non-positive (or non-finite) pivot."""
    n = D.shape[0]
    L = np.zeros_like(D)
    for j in range(n):
        pivot = D[j, j] - L[j, :j] @ L[j, :j]
        if not pivot > 0.0:
            return None
        L[j, j] = np.sqrt(pivot)
        L[j + 1 :, j] = (D[j + 1 :, j] - L[j + 1 :, :j] @ L[j, :j]) / L[j, j]
    return L


def _forward(L: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``L^-1 B`` for lower-triangular ``L`` (NaN propagates; no exception)."""
    X = np.array(B, dtype=np.float64, copy=True)
    for j in range(L.shape[0]):
        X[j] = (X[j] - L[j, :j] @ X[:j]) / L[j, j]
    return X


def _backward(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``L^-T b`` for lower-triangular ``L``."""
    x = np.array(b, dtype=np.float64, copy=True)
    for j in reversed(range(L.shape[0])):
        x[j] = (x[j] - L[j + 1 :, j] @ x[j + 1 :]) / L[j, j]
    return x


def execute(plan, slot_H, slot_g, factor) -> ReferenceResult:
    """Factor and solve ``plan`` on one instance's numbers in float64."""
    sym = plan.symbolic
    widths = sym.widths
    frame_of = _frame_table(sym)
    messages = {}  # message source -> (M, m)
    saved = []  # per front: (L, Z, y) or None if failed
    result = ReferenceResult()
    by_front = {}
    for r in plan.recoveries:
        by_front.setdefault(r.front, []).append(r)
    for f in plan.fronts:
        cols = {}
        n = 0
        for b in f.eliminated + f.separator:
            cols[b] = n
            n += widths[b]
        Hf = np.zeros((n, n))
        gf = np.zeros(n)
        for s in f.sources:
            if s in messages:
                Hs, gs = messages.pop(s)
            else:
                Hs, gs = np.asarray(slot_H[s], np.float64), np.asarray(slot_g[s], np.float64)
            A = np.zeros((Hs.shape[0], n))
            for lo, hi, blk, c0, c1, ch in plan.source_entries[s]:
                o = cols[blk]
                if ch == 0:
                    A[lo:hi, o + c0 : o + c1] += np.eye(hi - lo)
                else:
                    A[lo:hi, o + c0 : o + c1] += chain_matrix(plan, ch, frame_of[blk], factor)
            Hf += A.T @ Hs @ A
            gf += A.T @ gs
        ne = f.n_e
        D, G, C = Hf[:ne, :ne], Hf[:ne, ne:], Hf[ne:, ne:]
        h, c = gf[:ne], gf[ne:]
        L = _cholesky(D)
        if L is None:
            result.failed.append(f.index)
            L = np.full_like(D, np.nan)
        Z = _forward(L, G)
        y = _forward(L, h)
        if f.message >= 0:
            messages[f.message] = (C - Z.T @ Z, c - Z.T @ y)
        saved.append((L, Z, y))
    for r in by_front.get(-1, []):  # twists fixed to the world
        result.blocks[r.twist] = np.zeros(6)
    for f in reversed(plan.fronts):
        L, Z, y = saved[f.index]
        s = np.concatenate([result.blocks[b] for b in f.separator]) if f.separator else np.zeros(0)
        e = -_backward(L, y + Z @ s)
        o = 0
        for b in f.eliminated:
            result.blocks[b] = e[o : o + widths[b]]
            o += widths[b]
        for r in by_front.get(f.index, []):
            _recover(sym, r, result.blocks, factor, frame_of)
    return result


def _recover(sym, r, values, factor, frame_of):
    key, body = r.body
    x = sym.ranges[key].set
    t = frame_of[r.twist]
    v = np.zeros(6)
    if r.parent >= 0:
        v += factor("X", key, body, t) @ values[r.parent] if x.has_frame_change else values[r.parent]
    if r.tangent >= 0:
        v += factor("S", key, body, t) @ values[r.tangent]
    values[r.twist] = v


def _frame_table(sym) -> list:
    frame = [0] * sym.n_blocks
    for r in sym.ranges.values():
        for t in range(r.n_frames):
            lo = r.base + t * r.n_elements
            frame[lo : lo + r.n_elements] = [t] * r.n_elements
    return frame
