"""Trajectory IK (issue "Trajectory IK"): ``TrajectoryIKDense`` and ``TrajectoryIKBranch`` against float64
oracles, on the test device (``NEWTON_BRANCH_TEST_DEVICE``, default the CPU).

* A linear problem (two prismatic joints, per-frame position targets, a joint reference, velocity and
  acceleration smoothness; odd T, ragged frames) lands on the dense float64 least-squares optimum.
* The assembly of the superblocks equals a float64 assembly from the same Jacobian and residuals.
* The banded factor-and-solve passes the linear-solve gate on random SPD bands with fixed and ragged
  frames, outputs and workspaces poisoned first.
* Branch and Dense take the same steps and the same accept/reject history (UR10, G1).
* Fixed frames stay bitwise; a batch equals its problems solved one by one; bad input fails before any
  kernel launch, naming the item.
"""

from __future__ import annotations

import newton
import newton.ik as nik
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, loaded
from test_ik_adapter import G1_LINKS

from newton_branch.adapters import trajectory as tj
from newton_branch.adapters.ik import forward_kinematics
from newton_branch.baselines.trajectory import kernels

RESIDUAL_TOL, STEP_TOL = 1e-4, 5e-4  # the linear-solve gate
W_POS, W_REF, W_VEL, W_ACC, DT = 1.0, 1e-2, 0.05, 0.0005, 1.0 / 30.0
FAST_BRANCH = [("cyclic", "fused")]
EVERY_BRANCH = [(t, s) for t in tj.TIMES for s in ("fused", "cooperative")]


def make(kind, model, T, objectives, P, **kw):
    """``TrajectoryIKDense`` (``kind == "dense"``) or ``TrajectoryIKBranch`` under ``kind = (time, schedule)``."""
    if kind == "dense":
        return tj.TrajectoryIKDense(model, T, objectives, P, **kw)
    time, schedule = kind
    return tj.TrajectoryIKBranch(model, T, objectives, P, time=time, schedule=schedule, **kw)


def kind_id(kind) -> str:
    return kind if kind == "dense" else "branch-" + "-".join(kind)


def xy_model():
    """Two prismatic joints (x, then y) carrying one link: the link origin is ``(q0, q1, 0)``, so
    position residuals are linear in the coordinates."""
    builder = newton.ModelBuilder()
    a = builder.add_link(xform=wp.transform_identity(), mass=1.0)
    b = builder.add_link(xform=wp.transform_identity(), mass=1.0)
    j0 = builder.add_joint_prismatic(-1, a, axis=(1.0, 0.0, 0.0), limit_lower=-10.0, limit_upper=10.0)
    j1 = builder.add_joint_prismatic(a, b, axis=(0.0, 1.0, 0.0), limit_lower=-10.0, limit_upper=10.0)
    builder.add_articulation([j0, j1])
    return builder.finalize(device=DEVICE)


def linear_objectives(model, targets, ref):
    return [nik.IKObjectivePosition(1, wp.vec3(0.0, 0.0, 0.0), wp.array(targets, dtype=wp.vec3, device=DEVICE), weight=W_POS),
            tj.IKObjectiveJointReference(model, ref, weight=W_REF),
            tj.IKObjectiveSmoothness(model, 1, dt=DT, weight=W_VEL), tj.IKObjectiveSmoothness(model, 2, dt=DT, weight=W_ACC)]


def least_squares_optimum(q_in, targets, ref, counts, fixed, T):
    """The float64 least-squares optimum of the linear problem, per problem: unknowns the free frames'
    coordinates, the rest held at ``q_in``; ``(P*T, 2)`` with held rows copied."""
    P = len(counts)
    out = q_in.astype(np.float64).copy()
    for p in range(P):
        n = int(counts[p])
        entries = []  # residual rows: (coefficients over the n x 2 coordinates, constant)
        add = entries.append

        for t in range(n):
            for d in range(2):
                c = np.zeros((n, 2))
                c[t, d] = W_POS
                add((c, W_POS * targets[p * T + t, d]))
                c = np.zeros((n, 2))
                c[t, d] = W_REF
                add((c, W_REF * ref[d]))
        for w, stencil in ((W_VEL / DT, (-1.0, 1.0)), (W_ACC / DT**2, (1.0, -2.0, 1.0))):
            for t in range(n - len(stencil) + 1):
                for d in range(2):
                    c = np.zeros((n, 2))
                    for i, s in enumerate(stencil):
                        c[t + i, d] = w * s
                    add((c, 0.0))
        A = np.array([c.reshape(-1) for c, _ in entries])
        b = np.array([k for _, k in entries])
        free = np.array([t not in fixed for t in range(n)])
        cols = np.repeat(free, 2)
        held = q_in[p * T : p * T + n].astype(np.float64).reshape(-1)
        z, *_ = np.linalg.lstsq(A[:, cols], b - A[:, ~cols] @ held[~cols], rcond=None)
        sol = held.copy()
        sol[cols] = z
        out[p * T : p * T + n] = sol.reshape(n, 2)
    return out


@pytest.mark.parametrize("kind", ["dense", *FAST_BRANCH, *[pytest.param(k, marks=pytest.mark.slow) for k in EVERY_BRANCH if k not in FAST_BRANCH]],
                         ids=kind_id)
def test_linear_problem_lands_on_the_least_squares_optimum(kind, rng):
    model = xy_model()
    P, T, fixed = 2, 11, (0,)  # odd T: the last superblock (kb = 2) holds a padded frame
    counts = np.array([T, 8], np.int32)  # problem 1 is ragged: frames 8..10 are padding
    targets = np.zeros((P * T, 3), np.float32)
    targets[:, :2] = rng.uniform(-1.0, 1.0, (P * T, 2))
    ref = rng.uniform(-0.5, 0.5, 2).astype(np.float32)
    q_in = rng.uniform(-1.0, 1.0, (P * T, 2)).astype(np.float32)
    opt = make(kind, model, T, linear_objectives(model, targets, ref), P, fixed_frames=fixed, frame_counts=counts)
    assert opt.kb == 2 and opt.n_super == 6
    q = wp.array(q_in, dtype=wp.float32, device=DEVICE)
    out = wp.full(q.shape, float("nan"), dtype=wp.float32, device=DEVICE)
    opt.step(q, out, iterations=32)
    got = out.numpy()
    want = least_squares_optimum(q_in, targets, ref, counts, fixed, T)
    np.testing.assert_allclose(got, want, atol=1e-4, err_msg=f"{kind_id(kind)}: not the least-squares optimum")
    held = tj.frame_layout(T, P, fixed, counts, "test")[3] != kernels.FREE
    assert np.array_equal(got[held], q_in[held]), "fixed and padded rows must be the input, bit for bit"


def dense_band(d_bar, l_bar, p):
    """The float64 ``(S m, S m)`` matrix of trajectory ``p``'s superblocks."""
    S, m = d_bar.shape[1], d_bar.shape[2]
    H = np.zeros((S * m, S * m))
    for s in range(S):
        H[s * m : (s + 1) * m, s * m : (s + 1) * m] = d_bar[p, s]
    for s in range(S - 1):
        H[(s + 1) * m : (s + 2) * m, s * m : (s + 1) * m] = l_bar[p, s]
        H[s * m : (s + 1) * m, (s + 1) * m : (s + 2) * m] = l_bar[p, s].T
    return H


def ur10_problem(rng, P, T, derivatives=(1, 2)):
    model = loaded("ur10").model
    q0 = model.joint_q.numpy()
    qt = (q0[None] + rng.uniform(-0.6, 0.6, (P * T, model.joint_coord_count))).astype(np.float32)
    ee = model.body_count - 1
    pose = forward_kinematics(model, qt)[:, ee].astype(np.float32)
    objs = [nik.IKObjectivePosition(ee, wp.vec3(0.0, 0.0, 0.0), wp.array(pose[:, :3], dtype=wp.vec3, device=DEVICE)),
            nik.IKObjectiveRotation(ee, wp.quat_identity(), wp.array(pose[:, 3:], dtype=wp.vec4, device=DEVICE), weight=0.5),
            nik.IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper, weight=10.0),
            tj.IKObjectiveJointReference(model, q0, 1e-3)]
    objs += [tj.IKObjectiveSmoothness(model, d, weight=W_VEL if d == 1 else W_ACC) for d in derivatives]
    q_in = np.tile(q0, (P * T, 1)).astype(np.float32)
    q_in[::T] = qt[::T]
    return model, objs, q_in


def linearize(opt, q):
    """One iteration's linearization and assembly at ``q`` (damping ``lambda_initial``)."""
    opt.lambda_values.fill_(opt.lambda_initial)
    opt._evaluate(q, opt.residuals, opt.temporal, opt.trajectory_costs)
    opt._jacobian_at(opt._ctx_solver(q))
    opt.assemble()


def frame_normal_equations(opt, p):
    """Problem ``p``'s float64 ``(H, g)`` over ``S * kb`` frames from the optimizer's per-row Jacobian and
    residuals: ``J^T J + lambda_initial I`` and ``J^T r`` per frame (the temporal rows are the caller's)."""
    J, r = opt.jacobian.numpy().astype(np.float64), opt.residuals.numpy().astype(np.float64)
    T, D = opt.n_frames, opt.n_dofs
    n = opt.n_super * opt.kb * D
    H, g = np.zeros((n, n)), np.zeros(n)
    for t in range(T):
        row, sl = p * T + t, slice(t * D, (t + 1) * D)
        H[sl, sl] += J[row].T @ J[row] + opt.lambda_initial * np.eye(D)
        g[sl] += J[row].T @ r[row]
    return H, g


def check_superblocks(opt, p, H, g, state, atol=1e-4):
    """``H``, ``g`` with problem ``p``'s fixed and padded frames as identity rows (``state (T,)``) equal the
    assembled ``d_bar``, ``l_bar`` and ``b_bar``."""
    S, kb, D, T = opt.n_super, opt.kb, opt.n_dofs, opt.n_frames
    held = np.repeat(np.concatenate([state, np.full(S * kb - T, kernels.PADDED)]) != kernels.FREE, D)
    H, g = H.copy(), g.copy()
    H[held, :], H[:, held], g[held] = 0.0, 0.0, 0.0
    H[held, held] = 1.0
    np.testing.assert_allclose(dense_band(opt.d_bar.numpy(), opt.l_bar.numpy(), p), H, rtol=1e-5, atol=atol, err_msg=f"problem {p}: superblocks")
    np.testing.assert_allclose(opt.b_bar.numpy()[p].reshape(-1), g, rtol=1e-5, atol=1e-5 * max(1.0, atol / 1e-4),
                               err_msg=f"problem {p}: gradient")


def test_assembly_matches_a_float64_assembly(rng):
    """``d_bar``, ``l_bar``, ``b_bar`` equal the normal equations assembled in float64 from the same
    per-row Jacobian, residuals and smoothness stencils (fixed frames 0 and 4, a ragged problem, odd T)."""
    P, T, fixed = 2, 9, (0, 4)
    counts = np.array([9, 6], np.int32)
    model, objs, q_in = ur10_problem(rng, P, T)
    opt = tj.TrajectoryIKDense(model, T, objs, P, fixed_frames=fixed, frame_counts=counts)
    q_in += rng.uniform(-0.1, 0.1, q_in.shape).astype(np.float32)
    q = wp.array(q_in, dtype=wp.float32, device=DEVICE)
    linearize(opt, q)
    D = model.joint_dof_count
    state = tj.frame_layout(T, P, fixed, counts, "test")[3].reshape(P, T)
    coord = tj.scalar_dof_coordinates(model)
    for p in range(P):
        H, g = frame_normal_equations(opt, p)
        qp = q_in[p * T : (p + 1) * T].astype(np.float64)
        for obj in opt.smoothness:
            c = obj.coefficients().astype(np.float64)
            for t in range(int(counts[p]) - obj.width + 1):
                for d in np.flatnonzero(coord >= 0):
                    res = sum(c[i] * qp[t + i, coord[d]] for i in range(obj.width))
                    idx = [(t + i) * D + d for i in range(obj.width)]
                    H[np.ix_(idx, idx)] += np.outer(c, c)
                    g[idx] += c * res
        check_superblocks(opt, p, H, g, state[p])


def poison(opt):
    opt.x_bar.fill_(float("nan"))
    if isinstance(opt, tj.TrajectoryIKBranch):
        opt.solver.work.fill_(float("nan"))
    else:
        for a in (opt._L, opt._Wt, opt._y):
            a.fill_(float("nan"))


@pytest.mark.parametrize("kind", ["dense", *FAST_BRANCH, *[pytest.param(k, marks=pytest.mark.slow) for k in EVERY_BRANCH if k not in FAST_BRANCH]],
                         ids=kind_id)
def test_banded_solve_passes_the_linear_solve_gate(kind, rng):
    """Random SPD bands (fixed frame 0 and 3, a ragged problem, odd T) written into the assembled
    arrays, then ``_solve_banded`` with poisoned outputs and workspaces: the step passes the gate against
    the float64 solve and is exactly zero on fixed and padded frames; a second solve is identical."""
    P, T, fixed = 3, 7, (0, 3)
    counts = np.array([7, 5, 7], np.int32)
    model, objs, _ = ur10_problem(rng, P, T)
    opt = make(kind, model, T, objs, P, fixed_frames=fixed, frame_counts=counts)
    S, m, D, kb = opt.n_super, opt.block_width, model.joint_dof_count, opt.kb
    state = tj.frame_layout(T, P, fixed, counts, "test")[3].reshape(P, T)
    n = S * m
    d_bar, l_bar, b_bar = np.zeros((P, S, m, m)), np.zeros((P, max(S - 1, 1), m, m)), np.zeros((P, S, m))
    for p in range(P):
        blocks = np.arange(n) // m
        lower = rng.standard_normal((n, n)) / np.sqrt(m) * ((blocks[:, None] - blocks[None, :]) <= 1) * (blocks[:, None] >= blocks[None, :])
        H = lower @ lower.T + np.eye(n)  # block lower-bidiagonal times its transpose: SPD, block tridiagonal
        held = np.repeat(np.concatenate([state[p], np.full(S * kb - T, kernels.PADDED)]) != kernels.FREE, D)
        H[held, :], H[:, held] = 0.0, 0.0
        H[held, held] = 1.0
        g = rng.standard_normal(n)
        g[held] = 0.0
        for s in range(S):
            d_bar[p, s] = H[s * m : (s + 1) * m, s * m : (s + 1) * m]
            b_bar[p, s] = g[s * m : (s + 1) * m]
        for s in range(S - 1):
            l_bar[p, s] = H[(s + 1) * m : (s + 2) * m, s * m : (s + 1) * m]
    opt.d_bar.assign(d_bar.astype(np.float32))
    opt.l_bar.assign(l_bar.astype(np.float32))
    opt.b_bar.assign(b_bar.astype(np.float32))
    poison(opt)
    opt._solve_banded()
    got = opt.x_bar.numpy().reshape(P, -1).astype(np.float64)
    for p in range(P):
        H = dense_band(d_bar, l_bar, p)
        g = b_bar[p].reshape(-1)
        want = -np.linalg.solve(H, g)
        res = np.linalg.norm(H @ got[p] + g) / np.linalg.norm(g)
        err = np.abs(got[p] - want).max() / np.abs(want).max()
        assert res < RESIDUAL_TOL and err < STEP_TOL, f"{kind_id(kind)} problem {p}: relative residual {res:.3g}, step error {err:.3g}"
        held = np.repeat(np.concatenate([state[p], np.full(S * kb - T, kernels.PADDED)]) != kernels.FREE, D)
        assert np.all(got[p][held] == 0.0), f"{kind_id(kind)} problem {p}: fixed and padded frames must get an exactly-zero step"
    verdict = tj.gate.linear_solve_gate(d_bar, l_bar, b_bar, opt.x_bar.numpy())  # the benchmark's banded float64 gate agrees
    assert verdict["passed"], verdict
    first = opt.x_bar.numpy().copy()
    poison(opt)
    opt._solve_banded()
    np.testing.assert_array_equal(opt.x_bar.numpy(), first)


def test_linear_gate_reports_the_float32_floor_of_each_system(rng):
    """``float32_floor``: the relative residual of the float64 step rounded to float32. A well-conditioned
    band system's floor is far below the gate; one with eigenvalues from 1e-7 to 1 has a floor above it,
    so even the best float32 step (the rounded float64 one, whose residual the gate then reports as the
    floor) fails the residual criterion: conditioning, not a solver's error. The ill-conditioned system's
    right-hand side lies mostly along its smallest eigenvector, so its step is large against ``b`` whatever
    the draw (a random ``b`` left the floor at 7e-5 for some seeds)."""
    P, S, m = 2, 4, 3
    n = S * m
    d_bar, l_bar, b_bar = np.zeros((P, S, m, m)), np.zeros((P, S - 1, m, m)), np.zeros((P, S, m))
    for p, smallest in enumerate((0.5, 1e-7)):
        blocks = np.arange(n) // m
        band = np.abs(blocks[:, None] - blocks[None, :]) <= 1
        q, _ = np.linalg.qr(rng.standard_normal((n, n)))
        H = q @ np.diag(np.geomspace(smallest, 1.0, n)) @ q.T * band  # masked to the band
        H = H + np.eye(n) * max(0.0, 2e-7 - np.linalg.eigvalsh(H).min())  # SPD after masking
        b = rng.standard_normal(n)
        if smallest < 1e-3:
            b = np.linalg.eigh(H)[1][:, 0] + 1e-3 * b / np.linalg.norm(b)
        b_bar[p] = b.reshape(S, m)
        for s in range(S):
            d_bar[p, s] = H[s * m:(s + 1) * m, s * m:(s + 1) * m]
        for s in range(S - 1):
            l_bar[p, s] = H[(s + 1) * m:(s + 2) * m, s * m:(s + 1) * m]
    # the float64 step rounded to float32: from the gate's block Thomas (what it rounds) and, independently, from a
    # dense solve; on the ill-conditioned system the two float64 steps differ by ~1e-9, enough to round some of
    # their components apart, so their floors differ (up to 3x over 500 draws) but both lie above the gate
    best = tj.gate.band_solve(d_bar, l_bar, b_bar).astype(np.float32)  # the best float32 step
    floors, dense_floors = [], []
    for p in range(P):
        H, g = dense_band(d_bar, l_bar, p), b_bar[p].reshape(-1)
        for out, x32 in ((floors, best[p].reshape(-1).astype(np.float64)),
                         (dense_floors, (-np.linalg.solve(H, g)).astype(np.float32).astype(np.float64))):
            out.append(np.linalg.norm(H @ x32 + g) / np.linalg.norm(g))
    assert floors[0] < 1e-6 < tj.gate.RESIDUAL_TOL < floors[1], floors
    assert dense_floors[0] < 1e-6 < tj.gate.RESIDUAL_TOL < dense_floors[1], dense_floors
    verdict = tj.gate.linear_solve_gate(d_bar, l_bar, b_bar, best)
    assert verdict["worst_problem"] == 1 and not verdict["passed"], verdict
    assert verdict["float32_floor"]["worst_problem"] == pytest.approx(floors[1], rel=1e-5)
    assert verdict["float32_floor"]["max"] == pytest.approx(floors[1], rel=1e-5)
    assert verdict["relative_residual"] == pytest.approx(floors[1], rel=1e-5)


ROUNDING_BOUND = 1e-5  # a predicted reduction below this fraction of the cost is decided by float32 rounding


def history(opt, q, iterations=32):
    """``(accept flags, lambdas, steps, decisive)`` per iteration of a solve from ``q`` (in place);
    ``decisive[i, p]``: trajectory ``p``'s predicted reduction at iteration ``i`` is at least
    ``ROUNDING_BOUND`` of its cost, so its ratio test is not decided by rounding."""
    opt.lambda_values.fill_(opt.lambda_initial)
    acc, lam, steps, decisive = [], [], [], []
    for i in range(iterations):
        opt._step(q, iteration=i)
        acc.append(opt.accept_flags.numpy().copy())
        lam.append(opt.lambda_values.numpy().copy())
        steps.append(opt.dq_dof.numpy().reshape(opt.n_problems, -1).copy())
        decisive.append(opt.pred_reduction.numpy() >= ROUNDING_BOUND * opt.trajectory_costs.numpy())
    return np.array(acc), np.array(lam), np.array(steps), np.array(decisive)


def g1_problem(rng, P, T):
    model = loaded("g1").model
    q0 = model.joint_q.numpy()
    qt = np.tile(q0, (P * T, 1)).astype(np.float32)
    dofs = tj.scalar_dof_coordinates(model)
    qt[:, dofs[dofs >= 0]] += rng.uniform(-0.3, 0.3, (P * T, int((dofs >= 0).sum()))).astype(np.float32)
    body = forward_kinematics(model, qt)
    from newton_branch import Articulation

    art = Articulation.from_newton(model)
    objs = [nik.IKObjectivePosition(art.body_index(link), wp.vec3(0.0, 0.0, 0.0),
                                    wp.array(body[:, art.body_index(link), :3].astype(np.float32), dtype=wp.vec3, device=DEVICE))
            for link in G1_LINKS]
    objs += [nik.IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper, weight=10.0),
             tj.IKObjectiveSmoothness(model, 1, weight=W_VEL), tj.IKObjectiveSmoothness(model, 2, weight=W_ACC)]
    q_in = np.tile(q0, (P * T, 1)).astype(np.float32)
    q_in[::T] = qt[::T]
    return model, objs, q_in


def _decisive_iterations(decisive) -> list[int]:
    """Per trajectory, the iterations before the first one whose ratio test rounding decides."""
    return [int(np.argmin(d)) if not d.all() else len(d) for d in decisive.T]


def _decisive_draw(robot, rng, P, T, need=3, tries=12):
    """A draw (from ``rng``) whose dense solve has at least ``need`` decisive iterations in every
    trajectory, with that solver and its ``history``: a UR10 trajectory takes 3 or 4, but about one draw
    in thirteen has one with only 2 (its second iteration's predicted reduction already near float32
    resolution of the cost), and the comparison needs 3 where both solvers' tests are decisive."""
    counts = []
    for _ in range(tries):
        model, objs, q_in = ur10_problem(rng, P, T) if robot == "ur10" else g1_problem(rng, P, T)
        dense = tj.TrajectoryIKDense(model, T, objs, P)
        want = history(dense, wp.array(q_in, dtype=wp.float32, device=DEVICE))
        counts.append(_decisive_iterations(want[3]))
        if min(counts[-1]) >= need:
            return model, objs, q_in, dense, want
    pytest.fail(f"{robot}: no draw of {tries} has {need} decisive iterations per trajectory (counts {counts})")


@pytest.mark.parametrize("robot", ["ur10", pytest.param("g1", marks=pytest.mark.slow)])
def test_branch_takes_dense_steps(robot, rng):
    """From the same start, per trajectory, until the first iteration whose ratio test is decided by
    float32 rounding in either solver (predicted reduction below ``ROUNDING_BOUND`` of the cost; then
    each solver's own rounding picks accept or reject): the same accept/reject decisions and damping at
    every iteration, and steps equal within float32 rounding (1e-3 of the step, normwise); at least three
    such iterations are compared (LM converges quadratically here: 2-4 decisive iterations, then the
    predicted reductions fall below float32 resolution of the cost; the draw is one with at least 3 for
    dense, ``_decisive_draw``). After 32 iterations both reach the same cost (relative 1e-5)."""
    P, T = 2, 6
    model, objs, q_in, dense, want = _decisive_draw(robot, rng, P, T)
    for kind in FAST_BRANCH:
        branch = make(kind, model, T, objs, P)
        got = history(branch, wp.array(q_in, dtype=wp.float32, device=DEVICE))
        np.testing.assert_allclose(branch.trajectory_costs.numpy(), dense.trajectory_costs.numpy(), rtol=1e-5, atol=1e-7,
                                   err_msg=f"{robot} {kind_id(kind)}: final costs")
        for p in range(P):
            n = _decisive_iterations(want[3][:, p:p + 1] & got[3][:, p:p + 1])[0]
            what = f"{robot} {kind_id(kind)} problem {p}"
            assert n >= 3, f"{what}: only {n} iterations before rounding decides the ratio test; the comparison needs a harder start"
            assert np.array_equal(got[0][:n, p], want[0][:n, p]), f"{what}: accept history {got[0][:n, p]} vs dense {want[0][:n, p]}"
            np.testing.assert_array_equal(got[1][:n, p], want[1][:n, p], err_msg=f"{what}: damping history")
            for i in range(n):
                diff = np.linalg.norm(got[2][i, p] - want[2][i, p])
                assert diff <= 1e-3 * np.linalg.norm(want[2][i, p]) + 1e-7, f"{what}: iteration {i} step differs by {diff:.3g}"


def test_fixed_frames_are_bitwise_and_a_batch_equals_its_problems_one_by_one(rng):
    P, T = 3, 6
    model, objs, q_in = ur10_problem(rng, P, T)
    q = wp.array(q_in, dtype=wp.float32, device=DEVICE)
    tj.TrajectoryIKDense(model, T, objs, P, fixed_frames=(0, 2)).step(q, q, iterations=8)
    batch = q.numpy()
    assert np.array_equal(batch[0::T], q_in[0::T]) and np.array_equal(batch[2::T], q_in[2::T])
    pos, rot = objs[0].target_positions.numpy(), objs[1].target_rotations.numpy()
    for p in range(P):
        rows = slice(p * T, (p + 1) * T)
        one = [nik.IKObjectivePosition(objs[0].link_index, wp.vec3(0.0, 0.0, 0.0), wp.array(pos[rows], dtype=wp.vec3, device=DEVICE)),
               nik.IKObjectiveRotation(objs[1].link_index, wp.quat_identity(), wp.array(rot[rows], dtype=wp.vec4, device=DEVICE), weight=0.5),
               *objs[2:]]
        qp = wp.array(q_in[p * T : (p + 1) * T], dtype=wp.float32, device=DEVICE)
        tj.TrajectoryIKDense(model, T, one, 1, fixed_frames=(0, 2)).step(qp, qp, iterations=8)
        np.testing.assert_array_equal(qp.numpy(), batch[p * T : (p + 1) * T], err_msg=f"problem {p} alone differs from the batch")


def test_bad_input_fails_before_any_launch(rng, monkeypatch):
    P, T = 2, 5
    model, objs, q_in = ur10_problem(rng, P, T)
    launched = []
    monkeypatch.setattr(wp, "launch", lambda *a, **k: launched.append(a))
    monkeypatch.setattr(wp, "launch_tiled", lambda *a, **k: launched.append(a))
    nan_targets = objs[0].target_positions.numpy().copy()
    nan_targets[3, 1] = np.nan
    bad_objs = [nik.IKObjectivePosition(objs[0].link_index, wp.vec3(0.0, 0.0, 0.0), wp.array(nan_targets, dtype=wp.vec3, device=DEVICE)), *objs[1:]]
    short = [nik.IKObjectivePosition(objs[0].link_index, wp.vec3(0.0, 0.0, 0.0), wp.array(nan_targets[:P], dtype=wp.vec3, device=DEVICE)), *objs[1:]]
    cases = [
        (dict(n_frames=1), ValueError, "n_frames must be an int >= 2"),
        (dict(fixed_frames=(0, 5)), ValueError, "fixed frame 5 is out of range; frames are 0 .. 4"),
        (dict(frame_counts=[5, 7]), ValueError, "frame_counts of problem 1 is 7"),
        (dict(objectives=short), ValueError, "has 2 targets; a trajectory solve needs one per (problem, frame)"),
        (dict(objectives=bad_objs), ValueError, "targets of problems [3] are not finite"),
        (dict(objectives=[*objs, "velocity"]), TypeError, "objective 6 is a str"),
        (dict(memory_budget=1024), ValueError, "over the memory budget of 0.0 MiB"),
        (dict(time="sideways"), ValueError, "time 'sideways'; choose one of chrono, cyclic or 'auto'"),
    ]
    for change, exc, message in cases:
        args = {"n_frames": T, "objectives": objs, **{k: v for k, v in change.items() if k in ("n_frames", "objectives")}}
        kw = {k: v for k, v in change.items() if k not in ("n_frames", "objectives")}
        cls = tj.TrajectoryIKBranch if "time" in kw else tj.TrajectoryIKDense
        with pytest.raises(exc, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[").replace("]", r"\]")):
            cls(model, args["n_frames"], args["objectives"], P, **kw)
        assert not launched, f"{message}: a kernel was launched before the error"
    with pytest.raises(ValueError, match="derivative 4; choose 1 .velocity., 2 .acceleration. or 3 .jerk."):
        tj.IKObjectiveSmoothness(model, 4)


def replays_as_eager(opt, q0, iterations=32):
    """Solve from ``q0`` eagerly, record the same solve with wp.ScopedCapture, replay it into a zeroed output
    and check it equals the eager result and cost bit for bit; returns ``(eager, replayed, capture)``."""
    eager, replayed = wp.zeros_like(q0), wp.zeros_like(q0)
    opt.reset()
    opt.step(q0, eager, iterations=iterations)
    cost = opt.trajectory_costs.numpy().copy()
    with wp.ScopedCapture(device=DEVICE) as capture:
        opt.reset()
        opt.step(q0, replayed, iterations=iterations)
    replayed.zero_()
    wp.capture_launch(capture.graph)
    np.testing.assert_array_equal(replayed.numpy(), eager.numpy())
    np.testing.assert_array_equal(opt.trajectory_costs.numpy(), cost)
    return eager, replayed, capture


@pytest.mark.parametrize("kind", ["dense", *FAST_BRANCH], ids=kind_id)
def test_a_whole_solve_captures_and_replays(kind, rng):
    """A 32-iteration solve recorded with wp.ScopedCapture replays to the eager result, and re-reads
    targets changed in place."""
    P, T = 2, 5
    model, objs, q_in = ur10_problem(rng, P, T)
    opt = make(kind, model, T, objs, P)
    q0 = wp.array(q_in, dtype=wp.float32, device=DEVICE)
    eager, replayed, capture = replays_as_eager(opt, q0)
    want = eager.numpy().copy()
    pos = objs[0].target_positions.numpy()
    objs[0].set_target_positions(wp.array(pos + np.float32(0.05), dtype=wp.vec3, device=DEVICE))
    wp.capture_launch(capture.graph)
    assert not np.array_equal(replayed.numpy(), want)
    opt.reset()
    opt.step(q0, eager, iterations=32)
    np.testing.assert_array_equal(replayed.numpy(), eager.numpy())


def test_gated_problems_cover_small_batches_and_sample_large_ones():
    assert tj.gate.gated_problems(5).tolist() == [0, 1, 2, 3, 4]
    big = tj.gate.gated_problems(256)
    assert len(big) == tj.gate.GATED_PROBLEMS and big[0] == 0 and big[-1] == 255 and np.all(np.diff(big) > 0)
