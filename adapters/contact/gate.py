"""The contact gate (paper Sec. V-A): after a substep from the same state, branch's responses, row counts,
impulses and joint velocities within 2e-4 of native's, relative to ``max(1, max |native|)``. Shared by
the tests and ``bench/contact.py``. Host code (reads device arrays back)."""

from __future__ import annotations

import numpy as np

GATE = 2e-4
COMPARED = ("J", "Y", "diag", "impulses", "free_impulses", "joint_qd")


def substep_arrays(solver, state) -> dict:
    """What the gate compares after ``solver.step(..., state, ...)`` (host copies): the per-world row
    counts and, on the rows below them, ``J``, ``Y = H^-1 J^T``, the diagonal ``J Y`` and the
    impulses; the free-body impulses; ``state.joint_qd``."""
    count = solver._constraint_count.numpy().copy()
    Y = solver._Y_world.numpy()
    rows = np.arange(Y.shape[1])[None, :] < count[:, None]
    return {"count": count, "Y": Y[rows], "J": solver._J_world.numpy()[rows], "diag": solver._diag.numpy()[rows],
            "impulses": solver._impulses.numpy()[rows], "free_impulses": solver._mf_impulses.numpy().copy(),
            "joint_qd": state.joint_qd.numpy().copy()}


def compare_substep(native: dict, ours: dict) -> tuple[bool, str, float]:
    """``(passed, reason, worst relative difference)`` of two ``substep_arrays``."""
    if not np.array_equal(native["count"], ours["count"]):
        return False, f"row counts {ours['count'].tolist()} against native {native['count'].tolist()}", float("inf")
    worst, why = 0.0, "every array within the gate"
    for key in COMPARED:
        scale = max(1.0, float(np.abs(native[key]).max(initial=0.0)))
        err = float(np.abs(ours[key] - native[key]).max(initial=0.0)) / scale
        if err > worst:
            worst = err
            if err > GATE:
                why = f"{key} differs by {err:.2e} (relative to {scale:.3g}) > {GATE}"
    return worst <= GATE, why, worst
