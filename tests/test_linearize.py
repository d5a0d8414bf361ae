"""Generated linearize kernels: slots J~^T J~ | J~^T r~ | r~ against numpy, for every sample kind,
value layout and weight form, with rows from autodiff and from ``@term.jacobian``."""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from test_samples import _quat_to_matrix, axis_angle_error
from test_solver import DEVICE, random_blocks, random_robot_arrays

import newton_branch as br
from newton_branch.apps.problems import limit, orient, reach, smooth
from newton_branch.codegen import linearize
from newton_branch.codegen.writer import Provenance


def _slots(solver, term_index):
    plan = solver.plan
    sym = plan.symbolic
    start, end = sym.term_sources[term_index]
    w = sym.src_width[start]
    rows = sym.terms[term_index].rows
    work = solver.work.numpy()
    out = []
    for s in range(start, end):
        o = solver.workspace.slots + plan.layout.slot_offset[s]
        H = work[:, o : o + w * w].reshape(-1, w, w)
        g = work[:, o + w * w : o + w * w + w]
        r = work[:, o + w * w + w : o + w * w + w + rows]
        out.append((H, g, r))
    return out


def _skew(p):
    return np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])


def _check_slot(slot, i, J, r):
    H, g, rr = slot
    np.testing.assert_allclose(rr[i], r, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(H[i], J.T @ J, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(g[i], J.T @ r, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("layout", ["shared", "per_instance_frame"])
def test_reach_orient_limit_smooth_slots(layout, rng):
    robot = br.Articulation(parent=(-1, 0, 1, 1), dof_width=(6, 1, 2, 1))
    B, T = 3, 2
    u, x, a = random_blocks(robot, B, T, rng)
    ees = [2, 3]
    if layout == "shared":
        target = rng.standard_normal((2, 3)).astype(np.float32)
        weight = 1.7
    else:
        target = wp.array(rng.standard_normal((B, T, 2, 3)).astype(np.float32), dtype=wp.vec3, device=DEVICE)
        weight = rng.uniform(0.5, 2.0, (B, T, 2)).astype(np.float32)
    tq = rng.standard_normal(4)
    tq /= np.linalg.norm(tq)
    prob = br.Problem()
    prob.add(reach, b=x[ees], target=target, offset=(0.1, 0.2, -0.3), weight=weight)
    prob.add(orient, b=x[ees], target=tuple(tq), offset=(0.0, 0.0, 0.0, 1.0))
    prob.add(limit, d=u.dofs, lo=-0.2, hi=0.3, weight=br.per_instance(np.array([1.0, 2.0, 3.0], np.float32)))
    prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=30.0, weight=0.05)
    prob.add(br.damping(u, weight=1.0))
    plan = br.plan(prob, br.order.tree(u))
    solver = br.compile(plan, br.Schedule.serial(plan), device=DEVICE)
    solver.work.fill_(float("nan"))
    solver.linearize()
    pose = a["pose"].numpy()
    q = a["q"].numpy()
    tgt = target if isinstance(target, np.ndarray) else target.numpy()
    reach_slots, orient_slots, limit_slots, smooth_slots = (_slots(solver, k) for k in range(4))
    for i in range(B):
        for t in range(T):
            for e, b in enumerate(ees):
                s = t * 2 + e
                R = _quat_to_matrix(pose[i, t, b, 3:])
                p = R @ np.array([0.1, 0.2, -0.3]) + pose[i, t, b, :3]
                w = weight if np.isscalar(weight) else weight[i, t, e]
                tg = tgt[e] if tgt.ndim == 2 else tgt[i, t, e]
                _check_slot(reach_slots[s], i, w * np.hstack([np.eye(3), -_skew(p)]), w * (p - tg))
                err = axis_angle_error(pose[i, t, b, 3:], tq)
                _check_slot(orient_slots[s], i, np.hstack([np.zeros((3, 3)), np.eye(3)]), err)
            for d in range(robot.n_dofs):
                v = q[i, t, d]
                r = max(v - 0.3, 0.0) + max(-0.2 - v, 0.0)
                J = 1.0 if v > 0.3 else (-1.0 if v < -0.2 else 0.0)
                w = [1.0, 2.0, 3.0][i]
                _check_slot(limit_slots[t * robot.n_dofs + d], i, np.array([[w * J]]), np.array([w * r]))
        for d in range(robot.n_dofs):
            r = 0.05 * 30.0 * (q[i, 1, d] - q[i, 0, d])
            _check_slot(smooth_slots[d], i, 0.05 * 30.0 * np.array([[-1.0, 1.0]]), np.array([r]))


@br.residual
def offset_reach(b: br.Body, o: br.Tangent, target: wp.vec3) -> wp.vec3:
    """A body point plus a free offset block (calibration), against a target."""
    return br.position(b, wp.vec3(0.0)) + wp.vec3(o.value[0], o.value[1], o.value[2]) - target


_M36 = wp.types.matrix(shape=(3, 9), dtype=wp.float32)


@br.residual
def offset_reach_analytic(b: br.Body, o: br.Tangent, target: wp.vec3) -> wp.vec3:
    return br.position(b, wp.vec3(0.0)) + wp.vec3(o.value[0], o.value[1], o.value[2]) - target


@offset_reach_analytic.jacobian
def _offset_reach_rows(b: br.Body, o: br.Tangent, target: wp.vec3):
    p = wp.transform_get_translation(b.pose)
    J = _M36()
    for k in range(3):
        J[k, k] = 1.0
        J[k, 6 + k] = 1.0
    J[0, 4] = p[2]
    J[0, 5] = -p[1]
    J[1, 3] = -p[2]
    J[1, 5] = p[0]
    J[2, 3] = p[1]
    J[2, 4] = -p[0]
    return J


def test_free_block_samples_and_analytic_rows_match_autodiff():
    rng = np.random.default_rng(2)
    robot = br.Articulation(parent=(-1, 0), dof_width=(1, 1))
    u, x, a = random_blocks(robot, 2, None, rng)
    o = br.blocks(3, instances=2)
    tgt = rng.standard_normal(3).astype(np.float32)
    results = []
    for res in (offset_reach, offset_reach_analytic):
        prob = br.Problem()
        prob.add(res, b=x[1], o=o[0], target=tgt)
        prob.add(br.damping(u))
        prob.add(br.damping(o))
        plan = br.plan(prob, br.order.tree(u) + br.order.eliminate(o))
        solver = br.compile(plan, br.Schedule.levels(plan), device=DEVICE)
        solver.linearize()
        results.append(_slots(solver, 0)[0])
    p = a["pose"].numpy()[:, 1, :3]
    for i in range(2):
        J = np.hstack([np.eye(3), -_skew(p[i]), np.eye(3)])
        _check_slot(results[0], i, J, p[i] - tgt)
        _check_slot(results[1], i, J, p[i] - tgt)


def _fused_case(case, rng):
    """A problem of several residual kinds, compiled: ``(solver, its bound arrays, robot, frames)``."""
    robot = br.Articulation(parent=(-1, 0, 1, 1), dof_width=(6, 1, 2, 1))
    B = 3
    if case == "trajectory":  # twist samples with a by-reference value array, dof samples, two frames
        T = 2
        u, x, a = random_blocks(robot, B, T, rng)
        a["target"] = wp.array(rng.standard_normal((B, T, 2, 3)).astype(np.float32), dtype=wp.vec3, device=DEVICE)
        prob = br.Problem()
        prob.add(reach, b=x[[2, 3]], target=a["target"], offset=(0.1, 0.2, -0.3), weight=rng.uniform(0.5, 2.0, (B, T, 2)).astype(np.float32))
        prob.add(orient, b=x[[2, 3]], target=(0.0, 0.0, 0.6, 0.8), offset=(0.0, 0.0, 0.0, 1.0))
        prob.add(limit, d=u.dofs, lo=-0.2, hi=0.3, weight=br.per_instance(np.array([1.0, 2.0, 3.0], np.float32)))
        prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=30.0, weight=0.05)
        prob.add(br.damping(u, weight=1.0))
        plan = br.plan(prob, br.order.tree(u))
        return br.compile(plan, br.Schedule.serial(plan), device=DEVICE), a, robot, T
    # a free block sample (autodiff and analytic rows) next to twist and dof samples
    u, x, a = random_blocks(robot, B, None, rng)
    o = br.blocks(3, instances=B)
    a["target"] = wp.array(rng.standard_normal((B, 1, 3)).astype(np.float32), dtype=wp.vec3, device=DEVICE)
    prob = br.Problem()
    prob.add(offset_reach, b=x[3], o=o[0], target=a["target"])
    prob.add(offset_reach_analytic, b=x[2], o=o[0], target=(0.1, 0.0, 0.2))
    prob.add(reach, b=x[[1, 3]], target=np.zeros((2, 3), np.float32), offset=(0.0, 0.1, 0.0))
    prob.add(limit, d=u.dofs[[0, 6, 8]], lo=-0.2, hi=0.3)
    prob.add(br.damping(u))
    prob.add(br.damping(o))
    plan = br.plan(prob, br.order.tree(u) + br.order.eliminate(o))
    return br.compile(plan, br.Schedule.levels(plan), device=DEVICE), a, robot, None


@pytest.mark.parametrize("case", ["trajectory", "free_block"])
def test_fused_linearize_is_one_launch_equal_to_the_per_term_kernels(case, monkeypatch, rng):
    """``linearize()`` is one launch of the fused kernel, and it writes what the terms' own kernels
    write, word for word (workspace poisoned with NaN before each run, fresh inputs each round)."""
    solver, arrays, robot, T = _fused_case(case, rng)
    sym = solver.plan.symbolic
    residuals = [k for k, t in enumerate(sym.terms) if t.kind == "residual"]
    terms = solver.binding.residual_terms
    assert len(terms) == len(residuals) >= 3
    assert solver.report()["linearize_launches"] == 1 and "linearize_fused" in solver.generated[solver.binding.file.path.stem]
    fused = solver.binding.linearize_launch
    assert fused.dim == (sum(t.dim[0] for t in terms), solver.B)
    own = linearize.module(solver.binding.configs, Provenance.of("test", "linearize", solver.plan), term_kernels=True).module
    per_term = [getattr(own, f"linearize_{cfg.tag}") for cfg in solver.binding.configs]
    assert any(m["module"] == fused.kernel.module.name for m in solver.module_loads)
    slot_words = sum(h.size + g.size + r.size for k in residuals for h, g, r in _slots(solver, k))
    real_launch, launched = wp.launch, []

    def launch(kernel, *args, **kwargs):
        launched.append(kernel)
        return real_launch(kernel, *args, **kwargs)

    monkeypatch.setattr(wp, "launch", launch)
    for _ in range(2):  # fresh random state and targets, read by reference
        fresh = random_robot_arrays(robot, solver.B, T, rng)
        for name in ("pose", "q"):
            arrays[name].assign(fresh[name])
        arrays["target"].assign(rng.standard_normal(arrays["target"].shape + (3,)).astype(np.float32))
        solver.work.fill_(float("nan"))
        launched.clear()
        solver.linearize()
        assert launched == [fused.kernel]
        got = solver.work.numpy().copy()  # on the CPU numpy() is a view of the workspace
        solver.work.fill_(float("nan"))
        for term, kernel in zip(terms, per_term):
            real_launch(kernel, dim=term.dim, inputs=term.inputs, device=solver.device)
        want = solver.work.numpy()
        assert np.isfinite(want).sum() == slot_words  # the per-term kernels wrote every slot word (of every instance)
        np.testing.assert_array_equal(got, want)  # element by element, NaN where neither wrote
