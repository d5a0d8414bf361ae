"""The trajectory gate (paper Sec. V-A): every trajectory's final cost within ``COST_GATE`` (0.2%) of
native's (``gate_verdict``), and the linear-solve gate of the last LM iteration: its step against a
float64 block-Thomas solve of the same assembled superblocks, per trajectory.

Relative residual ``|H x + b| / |b|`` below ``RESIDUAL_TOL`` and step error ``max|x - x64| / max|x64|``
below ``STEP_TOL`` (``x64 = -H^-1 b`` in float64). Band storage as ``TrajectoryIKDense``: ``d_bar (P, S,
m, m)``, ``l_bar (P, max(S-1, 1), m, m)`` (``l_bar[p, s]`` is block ``(s+1, s)``), ``b_bar (P, S, m)``.
"""

from __future__ import annotations

import numpy as np

RESIDUAL_TOL, STEP_TOL = 1e-4, 5e-4
COST_GATE = 2e-3  # the matched-accuracy gate's cost criterion: final cost within 0.2%


def band_matvec(d_bar: np.ndarray, l_bar: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``H x`` for bands ``d_bar (..., S, m, m)``, ``l_bar (..., >= S-1, m, m)``, ``x (..., S, m)``, float64."""
    y = np.einsum("...sij,...sj->...si", d_bar, x)
    S = d_bar.shape[-3]
    if S > 1:
        e = l_bar[..., : S - 1, :, :]
        y[..., 1:, :] += np.einsum("...sij,...sj->...si", e, x[..., :-1, :])
        y[..., :-1, :] += np.einsum("...sji,...sj->...si", e, x[..., 1:, :])
    return y


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 b`` over stacked ``a (P, m, m)`` and ``b (P, m)`` or ``(P, m, k)``."""
    return np.linalg.solve(a, b[..., None])[..., 0] if b.ndim == a.ndim - 1 else np.linalg.solve(a, b)


def band_solve(d_bar: np.ndarray, l_bar: np.ndarray, b_bar: np.ndarray) -> np.ndarray:
    """``-H^-1 b`` for bands ``d_bar (..., S, m, m)``, ``l_bar``, ``b_bar (..., S, m)``: block Thomas in
    float64, every trajectory of the leading axes at once (``numpy.linalg`` on stacks)."""
    lead, (S, m) = d_bar.shape[:-3], d_bar.shape[-3:-1]
    d = np.asarray(d_bar, np.float64).reshape(-1, S, m, m)
    e = np.asarray(l_bar, np.float64).reshape(d.shape[0], -1, m, m)
    b = np.asarray(b_bar, np.float64).reshape(-1, S, m)
    L, Wt, y = [None] * S, [None] * S, [None] * S
    for s in range(S):
        A, r = d[:, s].copy(), -b[:, s]
        if s > 0:
            Wt[s] = _solve(L[s - 1], np.swapaxes(e[:, s - 1], -1, -2))  # W_s^T = L_{s-1}^-1 E_s^T
            A -= np.swapaxes(Wt[s], -1, -2) @ Wt[s]
            r = r - np.einsum("pji,pj->pi", Wt[s], y[s - 1])
        L[s] = np.linalg.cholesky(A)
        y[s] = _solve(L[s], r)
    x = np.zeros_like(b)
    for s in range(S - 1, -1, -1):
        z = y[s] - (np.einsum("pij,pj->pi", Wt[s + 1], x[:, s + 1]) if s + 1 < S else 0.0)
        x[:, s] = _solve(np.swapaxes(L[s], -1, -2), z)
    return x.reshape(*lead, S, m)


def relative_residuals(hx_plus_b: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``|H x + b| / |b|`` per row of ``(P, n)`` arrays (0 where ``b = 0``)."""
    nb = np.linalg.norm(b, axis=1)
    return np.where(nb > 0, np.linalg.norm(hx_plus_b, axis=1) / np.where(nb > 0, nb, 1.0), 0.0)


def verdict(hx_plus_b: np.ndarray, b: np.ndarray, x: np.ndarray, want: np.ndarray) -> dict:
    """The gate's measures over systems, one per row of ``(P, n)`` arrays (``H x + b``, ``b``, the step
    ``x`` and the float64 reference ``want = -H^-1 b``): ``relative_residual`` and ``step_error`` of the
    worst, ``worst_problem`` (its row) and ``passed``. Every caller (the band gate, external baselines)
    measures through it."""
    res = relative_residuals(hx_plus_b, b)
    scale = np.abs(want).max(axis=1)
    dx = np.abs(x - want).max(axis=1)
    err = np.where(scale > 0, dx / np.where(scale > 0, scale, 1.0), np.abs(x).max(axis=1))
    worst = int(np.argmax(np.maximum(res / RESIDUAL_TOL, err / STEP_TOL)))
    return {"relative_residual": float(res.max()), "step_error": float(err.max()), "worst_problem": worst,
            "passed": bool(res.max() < RESIDUAL_TOL and err.max() < STEP_TOL)}


def linear_solve_gate(d_bar, l_bar, b_bar, x_bar) -> dict:
    """The gate over every trajectory: ``relative_residual`` and ``step_error`` (the worst trajectory's),
    ``passed``, and ``worst_problem``; ``float32_floor``: the relative residual of the float64 step rounded
    to float32 (``worst_problem``: at the gate's worst problem; ``max``: over all), what no float32 step
    can go much below (the system's conditioning, not a solver's error)."""
    d, e, b, x = (np.asarray(a, np.float64) for a in (d_bar, l_bar, b_bar, x_bar))
    P = d.shape[0]
    rows = lambda a: a.reshape(P, -1)  # noqa: E731
    want = band_solve(d, e, b)
    out = verdict(rows(band_matvec(d, e, x) + b), rows(b), rows(x), rows(want))
    rounded = want.astype(np.float32).astype(np.float64)
    floor = relative_residuals(rows(band_matvec(d, e, rounded) + b), rows(b))
    out["float32_floor"] = {"worst_problem": float(floor[out["worst_problem"]]), "max": float(floor.max())}
    return out


GATED_PROBLEMS = 32  # at most this many trajectories per row: evenly spaced, the first and last included


def gated_problems(n_problems: int, limit: int = GATED_PROBLEMS) -> np.ndarray:
    """The trajectories ``of_solver`` checks: all of them up to ``limit``, else ``limit`` evenly spaced."""
    if n_problems <= limit:
        return np.arange(n_problems)
    return np.unique(np.linspace(0, n_problems - 1, limit).round().astype(int))


def of_solver(solver, limit: int = GATED_PROBLEMS) -> dict:
    """``linear_solve_gate`` of a trajectory solver's last iteration (its assembled system and step) on
    ``gated_problems`` (the float64 reference costs S (m^3) per trajectory; a sweep row at B = 256 and
    T = 2048 would spend a minute on it); ``problems`` lists them, ``worst_problem`` is a problem index."""
    idx = gated_problems(solver.n_problems, limit)
    d, e, b, x = (a.numpy()[idx] for a in (solver.d_bar, solver.l_bar, solver.b_bar, solver.x_bar))
    out = linear_solve_gate(d, e, b, x)
    out["worst_problem"] = int(idx[out["worst_problem"]])
    out["problems"] = idx.tolist() if len(idx) < solver.n_problems else "all"
    return out


def gate_verdict(costs: np.ndarray, native_costs: np.ndarray, solver=None, linear: dict | None = None) -> dict:
    """The trajectory rows' gate: every trajectory's final cost ``(P,)`` within ``COST_GATE`` of native's,
    and the linear-solve gate of ``solver``'s last iteration (``of_solver``), or ``linear``, a verdict of
    that form computed elsewhere (an external baseline's). Returns ``cost_rel_max``, ``cost_passed``,
    ``linear``, ``linear_passed`` and ``passed``."""
    rel = np.abs(np.asarray(costs) - native_costs) / np.maximum(np.abs(native_costs), 1e-12)
    lin = linear if linear is not None else of_solver(solver)
    cost_ok = bool(np.all(rel <= COST_GATE))
    return {"cost_rel_max": float(rel.max()), "cost_passed": cost_ok, "linear": lin, "linear_passed": lin["passed"],
            "passed": cost_ok and lin["passed"]}


def describe(verdict_: dict) -> str:
    """``gate_verdict``'s numbers as one sentence (the reason ``regress`` prints)."""
    return (f"costs within {verdict_['cost_rel_max']:.2%} of native (gate {COST_GATE:.1%}); linear solve: relative residual "
            f"{verdict_['linear']['relative_residual']:.2g}, step error {verdict_['linear']['step_error']:.2g}")
