"""The trajectory rows' linear-solve gate (paper Sec. V-A): the step of the last LM iteration against a
float64 block-Thomas solve of the same assembled superblocks, per trajectory.

Relative residual ``|H x + b| / |b|`` below ``RESIDUAL_TOL`` and step error ``max|x - x64| / max|x64|``
below ``STEP_TOL`` (``x64 = -H^-1 b`` in float64). Band storage as ``TrajectoryIKDense``: ``d_bar (P, S,
m, m)``, ``l_bar (P, max(S-1, 1), m, m)`` (``l_bar[p, s]`` is block ``(s+1, s)``), ``b_bar (P, S, m)``.
"""

from __future__ import annotations

import numpy as np

RESIDUAL_TOL, STEP_TOL = 1e-4, 5e-4


def band_matvec(d_bar: np.ndarray, l_bar: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``H x`` for one trajectory's band (``d_bar (S, m, m)``, ``l_bar``, ``x (S, m)``), float64."""
    y = np.einsum("sij,sj->si", d_bar, x)
    S = d_bar.shape[0]
    if S > 1:
        y[1:] += np.einsum("sij,sj->si", l_bar[: S - 1], x[:-1])
        y[:-1] += np.einsum("sji,sj->si", l_bar[: S - 1], x[1:])
    return y


def band_solve(d_bar: np.ndarray, l_bar: np.ndarray, b_bar: np.ndarray) -> np.ndarray:
    """``-H^-1 b`` for one trajectory's band, by block Thomas in float64 (``numpy.linalg``)."""
    S = d_bar.shape[0]
    L, Wt, y = [None] * S, [None] * S, [None] * S
    for s in range(S):
        A, r = d_bar[s].copy(), -b_bar[s]
        if s > 0:
            Wt[s] = np.linalg.solve(L[s - 1], l_bar[s - 1].T)  # W_s^T = L_{s-1}^-1 E_s^T
            A -= Wt[s].T @ Wt[s]
            r = r - Wt[s].T @ y[s - 1]
        L[s] = np.linalg.cholesky(A)
        y[s] = np.linalg.solve(L[s], r)
    x = np.zeros_like(b_bar)
    for s in range(S - 1, -1, -1):
        z = y[s] - (Wt[s + 1] @ x[s + 1] if s + 1 < S else 0.0)
        x[s] = np.linalg.solve(L[s].T, z)
    return x


def linear_solve_gate(d_bar, l_bar, b_bar, x_bar) -> dict:
    """The gate over every trajectory: ``relative_residual`` and ``step_error`` (the worst trajectory's),
    ``passed``, and ``worst_problem``."""
    d, e, b, x = (np.asarray(a, np.float64) for a in (d_bar, l_bar, b_bar, x_bar))
    res, err = [], []
    for p in range(d.shape[0]):
        want = band_solve(d[p], e[p], b[p])
        nb = np.linalg.norm(b[p])
        res.append(np.linalg.norm(band_matvec(d[p], e[p], x[p]) + b[p]) / nb if nb > 0 else 0.0)
        scale = np.abs(want).max()
        err.append(np.abs(x[p] - want).max() / scale if scale > 0 else float(np.abs(x[p]).max()))
    worst = int(np.argmax(np.maximum(np.array(res) / RESIDUAL_TOL, np.array(err) / STEP_TOL)))
    return {"relative_residual": float(max(res)), "step_error": float(max(err)), "worst_problem": worst,
            "passed": bool(max(res) < RESIDUAL_TOL and max(err) < STEP_TOL)}


def of_solver(solver) -> dict:
    """``linear_solve_gate`` of a trajectory solver's last iteration (its assembled system and step)."""
    return linear_solve_gate(solver.d_bar.numpy(), solver.l_bar.numpy(), solver.b_bar.numpy(), solver.x_bar.numpy())
