"""The contact gate (paper Sec. V-A): after a substep from the same state, branch's responses, row counts,
impulses and joint velocities within 2e-4 of native's, relative to ``max(1, max |native|)``. Shared by
the tests, the contact scenes and ``bench/contact.py``: ``lockstep`` steps two solvers side by side,
``substep_arrays`` reads what is compared back to the host, ``compare_substep`` / ``verdict`` judge it."""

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


def lockstep(native, ours, worlds, substeps: int, dt: float) -> list[tuple[dict, dict]]:
    """``substeps`` substeps of two solvers of ``worlds`` (``ContactWorlds``), each substep of both from the
    same state (native's trajectory from the start): per substep ``(native, ours)`` ``substep_arrays``.

    Both step from one state because standing contacts are chaotic: free-running, a 1e-7 difference of
    ``Y`` (float32 rounding of another factorization) grows to 1e-4 in the impulses within a few
    substeps, as it would between any two correct solvers."""
    (s0, s_native, s_ours), control, pipeline, contacts = worlds.substep_buffers(3)
    pairs = []
    for _ in range(substeps):
        pipeline.collide(s0, contacts)
        native.step(s0, s_native, control, contacts, dt)
        ours.step(s0, s_ours, control, contacts, dt)
        pairs.append((substep_arrays(native, s_native), substep_arrays(ours, s_ours)))
        s0.assign(s_native)
    return pairs


def verdict(pairs) -> tuple[bool, str, float]:
    """``(passed, reason, worst)`` of ``lockstep``'s pairs: every substep within the gate; the reason
    names the first substep (from 1) that is not; ``worst``: the largest relative difference."""
    worst, first = 0.0, None
    for k, (native, ours) in enumerate(pairs):
        ok, why, err = compare_substep(native, ours)
        worst = max(worst, err)
        if not ok and first is None:
            first = f"substep {k + 1}: {why}"
    return first is None, first or f"{len(pairs)} substeps within {GATE:g} of native (worst {worst:.1e})", worst
