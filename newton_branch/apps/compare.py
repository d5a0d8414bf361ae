"""``--compare native`` of ``newton-branch ik`` and ``traj``: the command's solver beside Newton's native one.

Native solves the same prepared problems (same targets, starts and iterations) right after the command's
solver, in the same process, timed by the same protocol (``apps.timing`` through ``scenes.solve`` or
``trajectories.solve``), and the command's result is gated against it (``verify``: the IK gate, or the
trajectory gate). ``ratio_to_native`` is the command's time over native's: below 1 the command's solver is
faster. Success: IK problems, or trajectory frames, with every end-effector within 1 mm and 0.01 rad.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

NATIVE = "native"
CHOICES = (NATIVE,)


def _fields(ours_s: float, native_s: float, native_success: float, passed: bool, reason: str, timing: str, **more) -> dict:
    """The summary keys every comparison adds (times in [ms] and [s], success as a fraction)."""
    return {"native_ms": native_s * 1e3, "ratio_to_native": ours_s / native_s, "native_success": native_success,
            "compare": {"solver": NATIVE, "native_time_per_solve_s": native_s, "native_timing": timing,
                        "gate_passed": bool(passed), "gate_reason": reason, **more}}


def ik(prep, ours, repeats: int, log: Callable[[str], None] | None = None) -> dict:
    """Solve ``prep`` (``scenes.Prepared``) with native as ``ours`` (``scenes.RunResult``) was solved, gate
    ``ours`` against it (``scene_gate.gate``) and return the comparison's summary keys."""
    from . import scenes
    from .scene_gate import gate

    options = {k: v for k, v in prep.scene.solver_options.items() if k == "jacobian_mode"}  # an IKSolver keyword: both take it
    native = scenes.solve(prep, NATIVE, options, repeats=repeats, log=log)
    passed, reason = gate(ours, native)
    m = native.metrics
    return _fields(ours.time_per_solve, native.time_per_solve, float(m["success_rate"]), passed, reason, native.timing,
                   native_position_error_max=float(np.max(m["position_error"])), native_cost_total=float(native.costs.sum()),
                   native_compile_seconds=native.compile_seconds)


def trajectory_success(result) -> float:
    """The fraction of a trajectory result's frames whose every end-effector is within 1 mm (and 0.01 rad
    with rotation targets): the IK thresholds, frame by frame."""
    from newton_branch.verify.ik import SUCCESS_POSITION, SUCCESS_ROTATION

    from .trajectories import tracking_errors

    pos, rot = tracking_errors(result)
    ok = (pos < SUCCESS_POSITION).all(axis=1)
    if rot is not None:
        ok &= (rot < SUCCESS_ROTATION).all(axis=1)
    return float(ok.mean())


def trajectory(prep, ours, log: Callable[[str], None] | None = None) -> dict:
    """Solve ``prep`` (``trajectories.Prepared``) with native (no options) as ``ours`` was solved, gate ``ours``
    against it (``trajectories.gate``) and return the comparison's summary keys, ``success_rate`` (ours) too."""
    from . import trajectories

    native = trajectories.solve(prep.with_solver(NATIVE), log=log)
    passed, reason = trajectories.gate(ours, native)
    out = _fields(ours.timing.median_ms * 1e-3, native.timing.median_ms * 1e-3, trajectory_success(native), passed, reason,
                  native.timing.describe(), native_cost_mean=float(np.mean(native.costs)))
    out["success_rate"] = trajectory_success(ours)
    return out


def describe(s: dict) -> list[str]:
    """The summary lines of a comparison (``s``: a command's summary with this module's keys)."""
    c = s["compare"]
    verdict = "pass" if c["gate_passed"] else "FAIL (the times are not at matched accuracy)"
    return [f"{'native':26}{s['native_ms']:.4g} ms, measured the same way in this process ({c['native_timing']})",
            f"{'ours / native':26}{s['ratio_to_native']:.3g} (below 1: ours faster)",
            f"{'matched accuracy':26}{verdict}: {c['gate_reason']}"]
