"""The IK gate (docs/design.md, paper Sec. V-A): quality of IK solutions and the matched-accuracy verdict.

The same measures for every solver, on the host in float64: ``quality`` from the solved end-effector
poses (``adapters.ik.ik_metrics`` computes them with Newton's kinematics), ``matched_accuracy`` and
``gate`` against a reference (native of the same cell), ``compare_problems`` problem by problem.
Pure numpy.
"""

from __future__ import annotations

import numpy as np

SUCCESS_POSITION = 1e-3  # [m]: an end-effector within this of its target counts as reached (quality)
SUCCESS_ROTATION = 1e-2  # [rad]


def quality(pose, joint_q, positions, rotations=None, *, offsets=None, rotation_offsets=None, limits=None) -> dict:
    """Quality of ``n`` IK solutions with ``E`` end-effectors.

    Args:
        pose: The end-effector bodies' poses ``(n, E, 7)`` (position, quaternion xyzw).
        joint_q: The solutions ``(n, n_coords)``.
        positions: Targets ``(n, E, 3)`` [m]; ``rotations``: targets ``(n, E, 4)`` (xyzw) or None.
        offsets: Points in each body's frame ``(E, 3)`` [m]; ``rotation_offsets``: ``(E, 4)``.
        limits: ``(coords, lower, upper)`` of the limited dofs (their coordinate and bounds), or None.

    Returns:
        ``position_error`` ``(n, E)`` [m], ``rotation_error`` ``(n, E)`` [rad] (with rotations),
        ``limit_violation`` ``(n,)`` [m or rad], ``position_rms``, ``position_max``, ``rotation_rms``,
        ``rotation_max``, ``limit_max``, ``success`` ``(n,)`` (within 1 mm and 0.01 rad) and ``success_rate``.
    """
    pose = np.asarray(pose, np.float64)
    joint_q = np.asarray(joint_q, np.float32)
    positions = np.asarray(positions, np.float64)
    E = pose.shape[1]
    offsets = np.zeros((E, 3)) if offsets is None else np.asarray(offsets, np.float64).reshape(E, 3)
    p = pose[..., :3] + quat_rotate(pose[..., 3:], np.broadcast_to(offsets, pose[..., :3].shape))
    pos_err = np.linalg.norm(p - positions, axis=-1)
    out = {"position_error": pos_err, "position_rms": float(np.sqrt(np.mean(pos_err**2))), "position_max": float(pos_err.max())}
    ok = pos_err < SUCCESS_POSITION
    if rotations is not None:
        rot_off = np.tile([0.0, 0, 0, 1], (E, 1)) if rotation_offsets is None else np.asarray(rotation_offsets, np.float64).reshape(E, 4)
        actual = quat_multiply(pose[..., 3:], np.broadcast_to(rot_off, pose[..., 3:].shape))
        target = np.asarray(rotations, np.float64)
        target = target / np.linalg.norm(target, axis=-1, keepdims=True)
        err = quat_multiply(actual, target * np.array([-1.0, -1.0, -1.0, 1.0]))  # actual * target^-1
        rot_err = 2.0 * np.arctan2(np.linalg.norm(err[..., :3], axis=-1), np.abs(err[..., 3]))
        out.update(rotation_error=rot_err, rotation_rms=float(np.sqrt(np.mean(rot_err**2))), rotation_max=float(rot_err.max()))
        ok &= rot_err < SUCCESS_ROTATION
    coords, lo, hi = limits if limits is not None else (np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    if len(coords):
        q = joint_q[:, coords].astype(np.float64)
        out["limit_violation"] = (np.maximum(q - hi, 0.0) + np.maximum(lo - q, 0.0)).max(axis=1)
    else:
        out["limit_violation"] = np.zeros(len(joint_q))
    out["limit_max"] = float(out["limit_violation"].max()) if len(joint_q) else 0.0
    out["success"] = ok.all(axis=1)
    out["success_rate"] = float(out["success"].mean())
    return out


GATE_RELATIVE = 2e-3


GATE_ABSOLUTE = {"position_rms": 1e-3, "position_max": 1e-3, "rotation_rms": 1e-3, "rotation_max": 1e-3, "limit_max": 1e-5}


def matched_accuracy(ours: dict, reference: dict, cost: float | None = None, reference_cost: float | None = None) -> tuple[bool, str]:
    """The matched-accuracy gate (docs/design.md, paper Sec. V-A): the final cost at most 0.2% above the
    reference's, or every quality metric at most 0.2% above the reference's plus 1 mm (position RMS and
    max), 1e-3 rad (rotation), 1e-5 (joint-limit violation). Returns ``(passed, reason)``."""
    if cost is not None and reference_cost is not None and cost <= reference_cost * (1.0 + GATE_RELATIVE):
        return True, f"cost {cost:.6g}, at most {GATE_RELATIVE:.1%} above the reference's {reference_cost:.6g}"
    failed = [f"{k} {ours[k]:.3g} > {reference[k]:.3g} (+0.2% +{tol:g})" for k, tol in GATE_ABSOLUTE.items()
              if k in reference and ours[k] > reference[k] * (1.0 + GATE_RELATIVE) + tol]
    if failed:
        return False, "; ".join(failed)
    return True, f"every quality metric at most {GATE_RELATIVE:.1%} (plus its allowance) above the reference's"


# a cost difference that matters problem by problem: that of one residual of the gate's 1 mm (0.5 r^2 at unit
# weight); converged problems differ by float32 rounding far below it
COST_ALLOWANCE = 0.5 * GATE_ABSOLUTE["position_max"] ** 2


def compare_problems(ours: dict, reference: dict, costs=None, reference_costs=None) -> dict:
    """Problem by problem, where two solvers' solutions of the same targets differ beyond the gate's
    allowances: the gate judges a cell by its totals and its single worst problem, so this says whether
    a failed gate is one problem or many, and which way the rest lean.

    ``ours``/``reference``: ``quality`` of the same ``n`` problems; ``costs``/``reference_costs``:
    their best costs ``(n,)`` (optional). Returns ``problems`` (n); ``worse``/``better``: problems whose
    position error (largest over the end-effectors) [m], rotation error [rad] or joint-limit violation
    exceeds the other solver's by more than 0.2% plus the gate's absolute allowance (1 mm, 1e-3 rad,
    1e-5); ``cost_worse``/``cost_better``: problems whose best cost exceeds the other's by more than
    0.2% and by more than ``COST_ALLOWANCE`` (with costs); ``worst_problem``: the problem where ``ours`` trails most in position error [m]
    and ``worst_position_excess`` that excess.
    """
    def per_problem(m, key):
        e = m.get(f"{key}_error")
        return None if e is None else np.asarray(e, np.float64).reshape(len(m["success"]), -1).max(axis=1)

    n = len(ours["success"])
    if len(reference["success"]) != n:
        raise ValueError(f"compare_problems: {n} problems against {len(reference['success'])} in the reference")
    worse = np.zeros(n, bool)
    better = np.zeros(n, bool)
    pairs = [(per_problem(ours, "position"), per_problem(reference, "position"), GATE_ABSOLUTE["position_max"]),
             (per_problem(ours, "rotation"), per_problem(reference, "rotation"), GATE_ABSOLUTE["rotation_max"]),
             (np.asarray(ours["limit_violation"], np.float64), np.asarray(reference["limit_violation"], np.float64), GATE_ABSOLUTE["limit_max"])]
    for a, b, tol in pairs:
        if a is None or b is None:
            continue
        worse |= a > b * (1.0 + GATE_RELATIVE) + tol
        better |= b > a * (1.0 + GATE_RELATIVE) + tol
    pos, ref_pos = pairs[0][0], pairs[0][1]
    excess = pos - ref_pos
    out = {"problems": n, "worse": int(worse.sum()), "better": int(better.sum()),
           "worst_problem": int(np.argmax(excess)), "worst_position_excess": float(excess.max())}
    if costs is not None and reference_costs is not None:
        c, rc = np.asarray(costs, np.float64), np.asarray(reference_costs, np.float64)
        out["cost_worse"] = int(np.sum(c > rc * (1.0 + GATE_RELATIVE) + COST_ALLOWANCE))
        out["cost_better"] = int(np.sum(rc > c * (1.0 + GATE_RELATIVE) + COST_ALLOWANCE))
    return out


def gate(ours: dict, reference: dict, costs=None, reference_costs=None) -> dict:
    """The matched-accuracy gate of one solver's ``quality`` against the reference's, judged on the summed
    best costs ``(n,)`` where both are given: ``passed``, ``reason`` and ``per_problem``
    (``compare_problems``: whether a failed gate is one problem or many)."""
    total = None if costs is None else float(np.sum(costs, dtype=np.float64))
    ref_total = None if reference_costs is None else float(np.sum(reference_costs, dtype=np.float64))
    passed, reason = matched_accuracy(ours, reference, total, ref_total)
    return {"passed": bool(passed), "reason": reason, "per_problem": compare_problems(ours, reference, costs, reference_costs)}


def describe_problems(per_problem: dict, reference: str = "native") -> str:
    """``compare_problems``'s counts as words: "worse than native on k of n problems, better on j"."""
    return (f"worse than {reference} on {per_problem['worse']} of {per_problem['problems']} problems, "
            f"better on {per_problem['better']}")


def quat_multiply(a, b):
    """Hamilton products ``a b`` of quaternions ``(..., 4)`` (xyzw), float64."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_rotate(q, v):
    """``v (..., 3)`` rotated by unit quaternions ``q (..., 4)`` (xyzw)."""
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)
