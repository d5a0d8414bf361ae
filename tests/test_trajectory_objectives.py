"""The trajectory objectives of issue 40 (jerk smoothness, the velocity-limit hinge, frame anchors, gravity
torques) in ``TrajectoryIKDense`` and ``TrajectoryIKBranch``, on the test device.

* Per term, a linear problem on two prismatic joints lands on its float64 least-squares optimum (the hinge's
  by an active-set iteration; the gravity torques of prismatic joints are constants) under dense and every
  branch (time, schedule).
* Each temporal term's residuals and Jacobian (``slope * coef``) against a float64 host evaluation and its
  finite differences; the superblocks against a float64 assembly with jerk (``kb = 3``).
* The hinge is exactly zero, residual and Jacobian, inside the limits; on an FR3 task that exceeds the
  limits without it, every joint velocity ends within 1% of its limit.
* Bad input raises ``ValueError`` naming the objective and the field, before any kernel launch.
"""

from __future__ import annotations

import newton.ik as nik
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, loaded
from test_trajectory import (
    DT,
    EVERY_BRANCH,
    FAST_BRANCH,
    W_ACC,
    W_POS,
    W_REF,
    W_VEL,
    check_superblocks,
    frame_normal_equations,
    kind_id,
    linearize,
    make,
    replays_as_eager,
    xy_model,
)

from newton_branch.adapters import trajectory as tj
from newton_branch.baselines.trajectory import kernels

W_JERK, W_HINGE, W_ANCHOR, W_GRAVITY = 1e-5, 0.5, 0.7, 0.05
P, T = 2, 11  # the shape of test_trajectory's linear problem: with kb = 2 its BRANCH solvers are reused
TERMS = ("jerk", "velocity_limit", "anchor", "gravity_torque")
KINDS = ["dense", *FAST_BRANCH, *[pytest.param(k, marks=pytest.mark.slow) for k in EVERY_BRANCH if k not in FAST_BRANCH]]


def linear_setup(term, rng):
    """The linear problem of ``term`` on the xy model: position targets and a joint reference on every
    frame, velocity smoothness, acceleration smoothness (jerk for ``"jerk"``: ``kb = 3``) and the term; frame 0
    fixed, problem 1 ragged (8 frames). Returns ``(model, objectives, q_in, counts, extra)``."""
    model = xy_model()
    counts = np.array([T, 8], np.int32)
    targets = np.zeros((P * T, 3), np.float32)
    targets[:, :2] = rng.uniform(-1.0, 1.0, (P * T, 2))
    w_vel = W_VEL
    if term == "velocity_limit":
        # ramps at 4 .. 6 m/s (plus 1 cm of noise), limits 15% below: the hinge binds, and the optimum fits closely
        # (a float32 cost resolves the optimum to ~ sqrt(eps) times the misfit, which must stay below 1e-4)
        speed = rng.uniform(4.0, 6.0, (P, 1, 2)) * rng.choice([-1.0, 1.0], (P, 1, 2))
        ramp = rng.uniform(-0.5, 0.5, (P, 1, 2)) + speed * DT * np.arange(T)[None, :, None] + rng.normal(0.0, 0.01, (P, T, 2))
        targets[:, :2] = ramp.reshape(P * T, 2)
        extra_limits, w_vel = np.abs(speed).min(axis=(0, 1)) / 1.15, 1e-3
    ref = rng.uniform(-0.5, 0.5, 2).astype(np.float32)
    q_in = rng.uniform(-1.0, 1.0, (P * T, 2)).astype(np.float32)
    if term == "velocity_limit":
        q_in[::T] = targets[::T, :2]  # the fixed frame 0 on the ramp
    objs = [nik.IKObjectivePosition(1, wp.vec3(0.0, 0.0, 0.0), wp.array(targets, dtype=wp.vec3, device=DEVICE), weight=W_POS),
            tj.IKObjectiveJointReference(model, ref, weight=W_REF), tj.IKObjectiveSmoothness(model, 1, dt=DT, weight=w_vel)]
    extra = {"targets": targets, "ref": ref, "stencils": [(w_vel / DT, (-1.0, 1.0))]}
    if term == "jerk":
        objs.append(tj.IKObjectiveSmoothness(model, 3, dt=DT, weight=W_JERK))
        extra["stencils"].append((W_JERK / DT**3, (-1.0, 3.0, -3.0, 1.0)))
    else:
        objs.append(tj.IKObjectiveSmoothness(model, 2, dt=DT, weight=W_ACC))
        extra["stencils"].append((W_ACC / DT**2, (1.0, -2.0, 1.0)))
    if term == "velocity_limit":
        extra["limits"] = extra_limits
        objs.append(tj.IKObjectiveVelocityLimit(model, extra["limits"], dt=DT, weight=W_HINGE))
    elif term == "anchor":  # frame 9 is padding for problem 1 (8 frames): its anchor must not act there
        extra["frames"], extra["anchor"] = (3, 6, 9), rng.uniform(-1.0, 1.0, (P, 3, 2))
        objs.append(tj.IKObjectiveFrameAnchor(model, extra["frames"], extra["anchor"], weight=W_ANCHOR))
    elif term == "gravity_torque":  # a tilted gravity: both prismatic joints hold a constant force
        model.gravity.assign(np.array([[-3.0, -9.0, 0.0]], np.float32))
        extra["torques"] = np.array([-2.0 * -3.0, -1.0 * -9.0])  # -M_j a_j . g: two bodies of 1 kg above x, one above y
        objs.append(tj.IKObjectiveGravityTorque(model, weight=W_GRAVITY))
    return model, objs, q_in, counts, extra


def float64_optimum(term, q_in, counts, extra, fixed=(0,)):
    """``(x, cost)``: the float64 least-squares optimum over the free frames' coordinates (held rows copied)
    and each problem's cost there. Residuals ``A x - b``; the hinge rows are those active at the current
    iterate, iterated until the active set repeats (its cost is convex and continuously differentiable); the
    gravity torques add a constant per frame."""
    out, costs = q_in.astype(np.float64).copy(), np.zeros(P)
    for p in range(P):
        n = int(counts[p])
        rows = []  # (coefficients over the n x 2 coordinates, constant)

        def row(entries, b, n=n, rows=rows):
            c = np.zeros((n, 2))
            for (t, d), v in entries.items():
                c[t, d] += v
            rows.append((c.reshape(-1), b))

        for t in range(n):
            for d in range(2):
                row({(t, d): W_POS}, W_POS * extra["targets"][p * T + t, d])
                row({(t, d): W_REF}, W_REF * extra["ref"][d])
        for w, stencil in extra["stencils"]:
            for t in range(n - len(stencil) + 1):
                for d in range(2):
                    row({(t + i, d): w * s for i, s in enumerate(stencil)}, 0.0)
        if term == "anchor":
            for i, f in enumerate(extra["frames"]):
                if f < n:
                    for d in range(2):
                        row({(f, d): W_ANCHOR}, W_ANCHOR * extra["anchor"][p, i, d])
        base = len(rows)
        held = q_in[p * T : p * T + n].astype(np.float64).reshape(-1)
        cols = np.repeat([t not in fixed for t in range(n)], 2)
        x, active = held.copy(), None
        for _ in range(100):
            del rows[base:]
            if term == "velocity_limit":
                v = np.diff(x.reshape(n, 2), axis=0) / DT
                now = tuple((t, d, np.sign(v[t, d])) for t in range(n - 1) for d in range(2) if abs(v[t, d]) > extra["limits"][d])
                if now == active:
                    break
                active = now
                for t, d, s in now:
                    row({(t + 1, d): s * W_HINGE / DT, (t, d): -s * W_HINGE / DT}, W_HINGE * extra["limits"][d])
            A = np.array([c for c, _ in rows])
            b = np.array([k for _, k in rows])
            z, *_ = np.linalg.lstsq(A[:, cols], b - A[:, ~cols] @ held[~cols], rcond=None)
            x = held.copy()
            x[cols] = z
            if term != "velocity_limit":
                break
        else:
            raise AssertionError(f"problem {p}: the hinge's active set did not settle")
        if term == "velocity_limit":
            assert active, "the hinge must be active at the optimum for the test to test it"
        out[p * T : p * T + n] = x.reshape(n, 2)
        costs[p] = np.sum((A @ x - b) ** 2) + (n * np.sum((W_GRAVITY * extra["torques"]) ** 2) if term == "gravity_torque" else 0.0)
    return out, costs


@pytest.mark.parametrize("term", TERMS)
@pytest.mark.parametrize("kind", KINDS, ids=kind_id)
def test_each_term_lands_on_the_float64_least_squares_optimum(term, kind, rng):
    """Per new term, the linear problem's 32-iteration solve equals its float64 optimum within 1e-4, held
    rows bit for bit, and its cost the optimum's (relative 1e-4: the gravity term's constant torques, the
    anchors of padded frames left out)."""
    model, objs, q_in, counts, extra = linear_setup(term, rng)
    opt = make(kind, model, T, objs, P, fixed_frames=(0,), frame_counts=counts)
    assert opt.kb == (3 if term == "jerk" else 2)
    q = wp.array(q_in, dtype=wp.float32, device=DEVICE)
    out = wp.full(q.shape, float("nan"), dtype=wp.float32, device=DEVICE)
    opt.step(q, out, iterations=32)
    got, (want, cost) = out.numpy(), float64_optimum(term, q_in, counts, extra)
    np.testing.assert_allclose(got, want, atol=1e-4, err_msg=f"{term}, {kind_id(kind)}: not the float64 least-squares optimum")
    held = tj.frame_layout(T, P, (0,), counts, "test")[3] != kernels.FREE
    assert np.array_equal(got[held], q_in[held]), "fixed and padded rows must be the input, bit for bit"
    np.testing.assert_allclose(opt.compute_costs(out).numpy(), cost, rtol=1e-4, err_msg=f"{term}, {kind_id(kind)}: cost")


def random_walk(model, rng, n_rows, step):
    """Coordinates ``(n_rows, C)``: the nominal pose plus a random walk of ``step`` [rad] per frame."""
    q = np.tile(model.joint_q.numpy(), (n_rows, 1)).astype(np.float64)
    coords = tj.scalar_dof_coordinates(model)
    c = coords[coords >= 0]
    q[:, c] += np.cumsum(rng.normal(0.0, step, (n_rows, len(c))), axis=0)
    return q.astype(np.float32)


def temporal_setup(rng, Pn=2, Tn=9):
    """The UR10 with position targets and the three temporal terms (jerk, hinge with the robot file's
    limits, anchors on frames 2 and 5), fixed frame 0."""
    model = loaded("ur10").model
    ee = model.body_count - 1
    targets = rng.uniform(-0.5, 0.5, (Pn * Tn, 3)).astype(np.float32)
    anchor = random_walk(model, rng, Pn * 2, 0.3).reshape(Pn, 2, -1)
    terms = [tj.IKObjectiveSmoothness(model, 3, weight=1e-5), tj.IKObjectiveVelocityLimit(model, weight=2.0),
             tj.IKObjectiveFrameAnchor(model, (2, 5), anchor, weight=0.5)]
    objs = [nik.IKObjectivePosition(ee, wp.vec3(0.0, 0.0, 0.0), wp.array(targets, dtype=wp.vec3, device=DEVICE)), *terms]
    return model, objs, terms, Pn, Tn


def test_temporal_jacobians_match_float64_finite_differences(rng):
    """At coordinates whose joint velocities straddle the UR10's limits, each temporal term's residuals
    (device, float32) equal the host float64 ones, and its Jacobian (``slope * coef`` on frame ``t + i``)
    equals central finite differences of the host residuals in float64."""
    model, objs, terms, Pn, Tn = temporal_setup(rng)
    opt = tj.TrajectoryIKDense(model, Tn, objs, Pn)
    q = random_walk(model, rng, Pn * Tn, 0.08)
    opt._evaluate(wp.array(q, dtype=wp.float32, device=DEVICE), opt.residuals, opt.temporal, opt.trajectory_costs)
    temporal, slope, coef = opt.temporal.numpy(), opt.temporal_slope.numpy(), opt._coef.numpy()
    coords = tj.scalar_dof_coordinates(model)
    h = 1e-6
    limited = terms[1].velocities(q, Tn)
    near = np.abs(np.abs(limited) - terms[1].limits) < 1e-3  # finite differences straddle the kink there
    assert 0.05 < (np.abs(limited) > terms[1].limits).mean() < 0.95, "the draw must put velocities on both sides of the limits"
    for k, obj in enumerate(terms):
        host = obj.residuals(q, Tn)
        n = host.shape[1]
        np.testing.assert_allclose(temporal[:, k, :n], host, rtol=1e-4, atol=2e-4, err_msg=obj.name)
        assert np.all(temporal[:, k, n:] == 0.0) and np.all(slope[:, k, n:] == 0.0), f"{obj.name}: residuals past the last stencil"
        for t_q in range(Tn):
            for d in np.flatnonzero(coords >= 0):
                up, down = q.astype(np.float64), q.astype(np.float64)
                up[t_q::Tn][:, coords[d]] += h  # frame t_q of every problem
                down[t_q::Tn][:, coords[d]] -= h
                fd = (obj.residuals(up, Tn) - obj.residuals(down, Tn))[:, :, d] / (2 * h)  # (P, n) over stencil starts
                jac = np.zeros_like(fd)
                for start in range(max(0, t_q - obj.span), min(n, t_q + 1)):
                    jac[:, start] = slope[:, k, start, d] * coef[k, t_q - start]
                mask = np.ones_like(fd, bool) if k != 1 else ~near[:, :, d]
                np.testing.assert_allclose(jac[mask], fd[mask], rtol=1e-4, atol=1e-4 * max(1.0, np.abs(fd).max()),
                                           err_msg=f"{obj.name}: d r / d q[frame {t_q}, dof {d}]")


def test_superblocks_with_jerk_match_a_float64_assembly(rng):
    """``kb = 3``: ``d_bar``, ``l_bar``, ``b_bar`` of the UR10 problem (jerk, hinge, anchors; fixed frames 0
    and 4, a ragged problem, T not a multiple of 3) equal the float64 normal equations of the per-frame
    Jacobian and the temporal rows (host residuals, Jacobian ``slope * coef``)."""
    model, objs, terms, Pn, Tn = temporal_setup(rng, Pn=2, Tn=10)
    fixed, counts = (0, 4), np.array([10, 7], np.int32)
    opt = tj.TrajectoryIKDense(model, Tn, objs, Pn, fixed_frames=fixed, frame_counts=counts)
    assert (opt.kb, opt.n_super, opt.block_width) == (3, 4, 18)
    linearize(opt, wp.array(random_walk(model, rng, Pn * Tn, 0.08), dtype=wp.float32, device=DEVICE))
    temporal, slope, coef = opt.temporal.numpy().astype(np.float64), opt.temporal_slope.numpy(), opt._coef.numpy().astype(np.float64)
    D = model.joint_dof_count
    state = tj.frame_layout(Tn, Pn, fixed, counts, "test")[3].reshape(Pn, Tn)
    coords = tj.scalar_dof_coordinates(model)
    for p in range(Pn):
        H, g = frame_normal_equations(opt, p)
        for k, obj in enumerate(terms):
            for start in range(int(counts[p]) - obj.width + 1):
                for d in np.flatnonzero(coords >= 0):
                    jac = slope[p, k, start, d] * coef[k, : obj.width]
                    idx = [(start + i) * D + d for i in range(obj.width)]
                    H[np.ix_(idx, idx)] += np.outer(jac, jac)
                    g[idx] += jac * temporal[p, k, start, d]
        check_superblocks(opt, p, H, g, state[p], atol=1e-3)


@pytest.mark.parametrize("kind", ["dense", *FAST_BRANCH], ids=kind_id)
def test_a_solve_with_every_term_captures_and_replays(kind, rng):
    """Jerk, hinge, anchors and gravity torques allocate nothing after construction: a 32-iteration solve
    recorded with wp.ScopedCapture replays to the eager result bit for bit."""
    model, objs, _, Pn, Tn = temporal_setup(rng)
    opt = make(kind, model, Tn, [*objs, tj.IKObjectiveGravityTorque(model, weight=1e-3)], Pn)
    replays_as_eager(opt, wp.array(random_walk(model, rng, Pn * Tn, 0.08), dtype=wp.float32, device=DEVICE))


def test_one_anchor_serves_solvers_of_different_batches(rng):
    """The solver keeps what ``bind`` returns: the same anchor objective in a batch of 2 and in each problem
    alone gives the batch's result, problem by problem, bit for bit."""
    model, objs, _, Pn, Tn = temporal_setup(rng)
    anchor = tj.IKObjectiveFrameAnchor(model, (2, 5), random_walk(model, rng, 2, 0.3), weight=0.5)  # one anchor per frame, every problem
    pos = objs[0]
    q = random_walk(model, rng, Pn * Tn, 0.08)
    targets = pos.target_positions.numpy()
    batch_solver = tj.TrajectoryIKDense(model, Tn, [pos, anchor], Pn)
    singles = [tj.TrajectoryIKDense(model, Tn, [nik.IKObjectivePosition(pos.link_index, wp.vec3(0.0, 0.0, 0.0),
                                                                        wp.array(targets[p * Tn:(p + 1) * Tn], dtype=wp.vec3, device=DEVICE)),
                                                anchor], 1) for p in range(Pn)]  # built before the batch solves
    batch = wp.array(q, dtype=wp.float32, device=DEVICE)
    batch_solver.step(batch, batch, iterations=8)
    for p, single in enumerate(singles):
        alone = wp.array(q[p * Tn:(p + 1) * Tn], dtype=wp.float32, device=DEVICE)
        single.step(alone, alone, iterations=8)
        np.testing.assert_array_equal(alone.numpy(), batch.numpy()[p * Tn:(p + 1) * Tn], err_msg=f"problem {p} alone")


def test_the_hinge_is_exactly_zero_inside_the_limits(rng):
    """Joint velocities below their limits: the hinge's residuals and slopes are exactly 0 and the
    superblocks are bit for bit those of the same problem without it; one velocity 1% above its limit
    gives ``weight * (|v| - L)`` there and only there."""
    model, objs, terms, Pn, Tn = temporal_setup(rng)
    hinge = terms[1]
    k = 1  # the hinge's slot among the temporal terms
    q = random_walk(model, rng, Pn * Tn, 0.01)
    assert np.all(np.abs(hinge.velocities(q, Tn)) < 0.5 * hinge.limits)
    qa = wp.array(q, dtype=wp.float32, device=DEVICE)
    with_hinge, without = tj.TrajectoryIKDense(model, Tn, objs, Pn), tj.TrajectoryIKDense(model, Tn, [o for o in objs if o is not hinge], Pn)
    for opt in (with_hinge, without):
        linearize(opt, qa)
    assert np.all(with_hinge.temporal.numpy()[:, k] == 0.0) and np.all(with_hinge.temporal_slope.numpy()[:, k] == 0.0)
    for name in ("d_bar", "l_bar", "b_bar"):
        assert np.array_equal(getattr(with_hinge, name).numpy(), getattr(without, name).numpy()), f"{name} differs with an inactive hinge"
    np.testing.assert_allclose(with_hinge.trajectory_costs.numpy(), without.trajectory_costs.numpy(), rtol=1e-6)
    d = int(np.flatnonzero(np.isfinite(hinge.limits))[2])
    c = int(tj.scalar_dof_coordinates(model)[d])
    q[4:Tn, c] += q[3, c] + 1.01 * hinge.limits[d] * hinge.dt - q[4, c]  # problem 0: frames 4 .. shifted, only 3 -> 4 speeds up
    with_hinge._evaluate(wp.array(q, dtype=wp.float32, device=DEVICE), with_hinge.residuals, with_hinge.temporal, with_hinge.trajectory_costs)
    r, s = with_hinge.temporal.numpy()[:, k], with_hinge.temporal_slope.numpy()[:, k]
    assert r[0, 3, d] == pytest.approx(hinge.weight * 0.01 * hinge.limits[d], rel=2e-3) and s[0, 3, d] == hinge.weight
    assert np.count_nonzero(r) == 1 and np.count_nonzero(s) == 1, "only the pushed pair exceeds its limit"


def _velocity_ratio(prep, joint_q) -> float:
    """max over joints of max |v| / limit (the robot file's limits)."""
    from newton_branch.apps import trajectories

    coords = tj.scalar_dof_coordinates(prep.loaded.model)
    task = prep.task
    q = joint_q.reshape(task.problems, task.frames, -1)[:, :, coords[coords >= 0]].astype(np.float64)
    return max(r["ratio"] for r in trajectories.velocity_limit_report(prep, np.diff(q, axis=1) / task.dt))


def test_velocity_limit_holds_an_fr3_task_within_one_percent(rng):
    """An FR3 waypoint task that exceeds its joint velocity limits (the robot file's) without the hinge: with
    ``velocity_limit`` weight 10 (``--velocity-limit 10``), after the task's 32 iterations every joint's
    velocity is within 1% of its limit. Task: 30 frames, 3 waypoints of scale 1 rad, no velocity
    smoothing (acceleration only); draws seeds until one exceeds the limits by 5%."""
    from newton_branch.apps import trajectories
    from newton_branch.apps.scene_common import resolve_robot

    def solve(seed, weight):
        task = trajectories.TrajectoryTask(robot=resolve_robot("fr3"), frames=30, waypoints=3, scale=1.0, seed=seed, solver="branch",
                                           options={"time": "cyclic", "schedule": "fused"}, weights={"velocity": 0.0, "velocity_limit": weight})
        prep = trajectories.prepare(task, DEVICE)
        solver, q_in, out = trajectories.build(prep)
        solver.step(q_in, out, iterations=task.iterations)
        return prep, out.numpy()

    tried = []
    for _ in range(12):
        seed = int(rng.integers(1 << 30))
        prep, q = solve(seed, 0.0)
        tried.append(round(_velocity_ratio(prep, q), 3))
        if tried[-1] > 1.05:
            break
    else:
        pytest.fail(f"no draw exceeds the FR3's velocity limits by 5% without the hinge (max |v| / limit: {tried})")
    prep, q = solve(seed, 10.0)
    ratio = _velocity_ratio(prep, q)
    assert ratio <= 1.01, f"task seed {seed}: max |v| / limit {ratio:.4f} with the hinge ({tried[-1]} without)"


def test_bad_input_names_the_objective_and_the_field(monkeypatch):
    """Each bad input raises ValueError naming the objective and the field, and nothing is launched."""
    model = loaded("ur10").model
    launched = []
    monkeypatch.setattr(wp, "launch", lambda *a, **k: launched.append(a))
    monkeypatch.setattr(wp, "launch_tiled", lambda *a, **k: launched.append(a))
    ee = model.body_count - 1
    pos = nik.IKObjectivePosition(ee, wp.vec3(0.0, 0.0, 0.0), wp.zeros(2 * 6, dtype=wp.vec3, device=DEVICE))
    q0 = model.joint_q.numpy()
    limits = model.joint_velocity_limit.numpy().copy()
    limits[2] = 0.0
    cases = [  # (build, fragments the message holds)
        (lambda: tj.IKObjectiveSmoothness(model, 0), ["IKObjectiveSmoothness: derivative 0; choose 1 (velocity), 2 (acceleration) or 3 (jerk)"]),
        (lambda: tj.IKObjectiveSmoothness(model, 4), ["IKObjectiveSmoothness: derivative 4; choose 1"]),
        (lambda: tj.IKObjectiveSmoothness(model, 3, dt=0.0), ["IKObjectiveSmoothness: dt must be a positive time step in seconds, got 0.0"]),
        (lambda: tj.IKObjectiveSmoothness(model, 3, dt=-1 / 30), ["IKObjectiveSmoothness: dt must be a positive time step"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, dt=0.0), ["IKObjectiveVelocityLimit: dt must be a positive time step in seconds"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, limits=0.0), ["IKObjectiveVelocityLimit: limits must be positive velocities", "dof 0 has 0.0"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, limits=-2.0), ["IKObjectiveVelocityLimit: limits must be positive", "dof 0 has -2.0"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, limits=limits), ["IKObjectiveVelocityLimit: limits must be positive", "dof 2 has 0.0"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, limits=[np.nan] * 6), ["IKObjectiveVelocityLimit: limits must be positive", "dof 0 has nan"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, limits=[1.0] * 5), ["IKObjectiveVelocityLimit: limits has 5 entries"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, limits=np.inf), ["IKObjectiveVelocityLimit: limits: no dof of a one-coordinate joint has"]),
        (lambda: tj.IKObjectiveVelocityLimit(model, weight=-1.0), ["IKObjectiveVelocityLimit: weight must be finite and >= 0"]),
        (lambda: tj.IKObjectiveFrameAnchor(model, (), q0), ["IKObjectiveFrameAnchor: frames is empty"]),
        (lambda: tj.IKObjectiveFrameAnchor(model, (2, -1), q0), ["IKObjectiveFrameAnchor: frames: -1 is not a frame index"]),
        (lambda: tj.IKObjectiveFrameAnchor(model, (2, 2), q0), ["IKObjectiveFrameAnchor: frames [2, 2] repeats a frame"]),
        (lambda: tj.IKObjectiveFrameAnchor(model, (2, 3), q0[:4]), ["IKObjectiveFrameAnchor: q_anchor has shape (4,)"]),
        (lambda: tj.IKObjectiveFrameAnchor(model, 2, np.full_like(q0, np.nan)), ["IKObjectiveFrameAnchor: q_anchor is not finite"]),
        (lambda: tj.TrajectoryIKDense(model, 6, [pos, tj.IKObjectiveFrameAnchor(model, (2, 6), q0)], 2),
         ["TrajectoryIKDense: IKObjectiveFrameAnchor: frames: frame 6 is out of range; the trajectory has frames 0 .. 5"]),
        (lambda: tj.TrajectoryIKDense(model, 6, [pos, tj.IKObjectiveFrameAnchor(model, (0, 3), q0)], 2),
         ["TrajectoryIKDense: IKObjectiveFrameAnchor: frames: frame 0 is fixed (fixed_frames pins it)"]),
        (lambda: tj.TrajectoryIKBranch(model, 6, [pos, tj.IKObjectiveFrameAnchor(model, 3, q0)], 2, fixed_frames=(0, 3)),
         ["TrajectoryIKBranch: IKObjectiveFrameAnchor: frames: frame 3 is fixed"]),
        (lambda: tj.TrajectoryIKDense(model, 6, [pos, tj.IKObjectiveFrameAnchor(model, 3, np.tile(q0, (3, 1, 1)))], 2),
         ["TrajectoryIKDense: IKObjectiveFrameAnchor: q_anchor holds 3 problems; the solver has 2"]),
        (lambda: tj.IKObjectiveGravityTorque(model, weight=np.nan), ["IKObjectiveGravityTorque: weight must be finite and >= 0"]),
    ]
    for build, fragments in cases:
        with pytest.raises(ValueError) as info:
            build()
        assert all(f in str(info.value) for f in fragments), (str(info.value), fragments)
        assert not launched, f"{fragments[0]}: a kernel was launched before the error"
