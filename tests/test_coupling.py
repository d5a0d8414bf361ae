"""``br.coupling``: a by-reference coupling term between paired blocks, against the float64 oracle.

The trajectory solver's shape of problem (issue "Trajectory IK", build item 1): free frame blocks ``o``
(``br.blocks(m, instances=B, frames=S)``), ``br.quadratic`` on each frame's block (the diagonal
superblocks) and ``br.coupling(o[:, :-1], o[:, 1:], C)`` between neighbouring frames (the off-diagonal
ones): a block-tridiagonal SPD system, solved with ``solve(rhs=g, on=o)`` (``z = -H^-1 g``) and read with
``Step.blocks``. Every plan (one dense front, chronological and cyclic frames) under every schedule and
specialised variant passes the linear-solve gate (relative residual < 1e-4, step error < 5e-4) against
the dense float64 solve, with poisoned workspace and outputs; the oracle's assembled ``H`` equals the
matrix built here (the coefficient gather is checked, not trusted); ``C`` is read by reference.
"""

from __future__ import annotations

import numpy as np
import pytest
import warp as wp
from test_solver import DEVICE, VARIANTS, compile_variant

import newton_branch as br
from newton_branch import oracle

PLAN_ORDERS = {"dense": lambda o: br.order.eliminate(o, together=True), "chrono": lambda o: br.order.frames(o, time="chrono"),
          "cyclic": lambda o: br.order.frames(o, time="cyclic")}
RESIDUAL_TOL, STEP_TOL = 1e-4, 5e-4  # the linear-solve gate


def tridiagonal(rng, B, S, m, c_scale=0.4):
    """SPD diagonal blocks ``D (B, S, 1, m, m)`` and couplings ``C (B, S-1, m, m)`` with ``|C|`` small
    enough against ``D`` that the block-tridiagonal matrix is SPD (checked)."""
    A = rng.standard_normal((B, S, 1, m, m))
    D = (A @ np.swapaxes(A, -1, -2) / m + 2.0 * np.eye(m)).astype(np.float32)
    C = (c_scale * rng.standard_normal((B, S - 1, m, m)) / np.sqrt(m)).astype(np.float32)
    return D, C


def dense_matrix(D, C) -> np.ndarray:
    """The float64 ``(B, S m, S m)`` matrix of diagonal blocks ``D[:, t, 0]`` and couplings ``C[:, t]``."""
    B, S, _, m, _ = D.shape
    H = np.zeros((B, S * m, S * m))
    for t in range(S):
        H[:, t * m : (t + 1) * m, t * m : (t + 1) * m] = D[:, t, 0]
    for t in range(S - 1):
        H[:, t * m : (t + 1) * m, (t + 1) * m : (t + 2) * m] = C[:, t]
        H[:, (t + 1) * m : (t + 2) * m, t * m : (t + 1) * m] = np.swapaxes(C[:, t], -1, -2)
    return H


def solve_poisoned(solver, o, g):
    """``solve(rhs=g, on=o)`` after ``factor()`` with a NaN-poisoned workspace and output; ``(B, S*m)``."""
    solver.work.fill_(float("nan"))
    solver.factor()
    out = wp.full((solver.B, o.frames, o.n_elements, o.width), float("nan"), dtype=wp.float32, device=DEVICE)
    solver.solve(rhs=wp.array(g.reshape(solver.B, -1), dtype=wp.float32, device=DEVICE), on=o).blocks(o, out=out)
    return out.numpy().reshape(solver.B, -1)


def gate(got, H, g, what: str):
    """The linear-solve gate against the dense float64 solve, instance by instance."""
    for i in range(H.shape[0]):
        want = -np.linalg.solve(H[i], g[i].reshape(-1).astype(np.float64))
        res = np.linalg.norm(H[i] @ got[i] + g[i].reshape(-1)) / np.linalg.norm(g[i])
        err = np.abs(got[i] - want).max() / np.abs(want).max()
        assert res < RESIDUAL_TOL and err < STEP_TOL, f"{what} instance {i}: relative residual {res:.3g}, step error {err:.3g}"


def build(rng, B, S, m, C_layout="per-instance"):
    o = br.blocks(m, instances=B, frames=S, name="o")
    D, C = tridiagonal(rng, B, S, m)
    if C_layout == "shared":
        C[:] = C[0, 0]
        C_bound = C[0, 0]
    elif C_layout == "per-frame":
        C[:] = C[0]
        C_bound = C[0]
    elif C_layout == "per-instance-element":
        C_bound = C[:, :, None]
    else:
        C_bound = C
    prob = br.Problem()
    prob.add(br.quadratic(o, D), name="diagonal")
    prob.add(br.coupling(o[:, :-1], o[:, 1:], C_bound), name="neighbours")
    return prob, o, D, C


def check(prob, o, D, C, order, variants, rng):
    plan = br.plan(prob, PLAN_ORDERS[order](o))
    H = dense_matrix(D, C)
    g = rng.standard_normal((D.shape[0], o.frames, o.width)).astype(np.float32)
    for kind, specialize in variants:
        solver = compile_variant(plan, kind, specialize)
        got = solve_poisoned(solver, o, g)
        what = f"{order} plan, {kind} (specialize={specialize})"
        assert np.all(np.isfinite(got)), what
        gate(got, H, g, what)
        for i in range(H.shape[0]):
            np.testing.assert_allclose(oracle.of_solver(solver, i).H, H[i], atol=1e-6, err_msg=what)
        np.testing.assert_array_equal(solve_poisoned(solver, o, g), got, err_msg=f"{what}: a second run differs")


@pytest.mark.parametrize("order", list(PLAN_ORDERS))
def test_block_tridiagonal_fast_variants(order, rng):
    prob, o, D, C = build(rng, 3, 6, 3)
    check(prob, o, D, C, order, (("serial", False), ("levels", False)), rng)


@pytest.mark.slow
@pytest.mark.parametrize("order", list(PLAN_ORDERS))
def test_block_tridiagonal_every_schedule(order, rng):
    prob, o, D, C = build(rng, 3, 7, 4)
    check(prob, o, D, C, order, VARIANTS, rng)


@pytest.mark.parametrize("layout", ["shared", "per-frame", "per-instance-element"])
def test_every_layout_of_C(layout, rng):
    prob, o, D, C = build(rng, 2, 5, 2, C_layout=layout)
    check(prob, o, D, C, "chrono", (("serial", False),), rng)


def test_C_is_read_by_reference(rng):
    B, S, m = 2, 4, 3
    o = br.blocks(m, instances=B, frames=S)
    D, C = tridiagonal(rng, B, S, m)
    C_dev = wp.array(C, dtype=wp.float32, device=DEVICE)
    prob = br.Problem()
    prob.add(br.quadratic(o, D))
    prob.add(br.coupling(o[:, :-1], o[:, 1:], C_dev))
    solver = compile_variant(br.plan(prob, PLAN_ORDERS["cyclic"](o)), "serial", True)
    g = rng.standard_normal((B, S, m)).astype(np.float32)
    gate(solve_poisoned(solver, o, g), dense_matrix(D, C), g, "before")
    C2 = tridiagonal(rng, B, S, m)[1]
    C_dev.assign(C2)  # the next factor() reads the new couplings, without recompiling
    gate(solve_poisoned(solver, o, g), dense_matrix(D, C2), g, "after assigning C")


def test_coupling_two_block_sets_of_other_widths(rng):
    """Unframed blocks ``p`` (width 2) and ``q`` (width 3), pairs ``(p_k, q_k)``: ``C`` of shape ``(E, 2, 3)``."""
    B, E = 2, 3
    p, q = br.blocks(2, instances=B, count=E, name="p"), br.blocks(3, instances=B, count=E, name="q")
    Dp = np.broadcast_to(3.0 * np.eye(2, dtype=np.float32), (E, 2, 2)).copy()
    Dq = np.broadcast_to(3.0 * np.eye(3, dtype=np.float32), (E, 3, 3)).copy()
    C = (0.5 * rng.standard_normal((E, 2, 3))).astype(np.float32)
    prob = br.Problem()
    prob.add(br.quadratic(p, Dp))
    prob.add(br.quadratic(q, Dq))
    prob.add(br.coupling(p, q, C))
    plan = br.plan(prob, br.order.eliminate(p) + br.order.eliminate(q))
    solver = compile_variant(plan, "serial", False)
    H = np.zeros((2 * E + 3 * E,) * 2)
    for k in range(E):
        H[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = Dp[k]
        H[2 * E + 3 * k : 2 * E + 3 * k + 3, 2 * E + 3 * k : 2 * E + 3 * k + 3] = Dq[k]
        H[2 * k : 2 * k + 2, 2 * E + 3 * k : 2 * E + 3 * k + 3] = C[k]
        H[2 * E + 3 * k : 2 * E + 3 * k + 3, 2 * k : 2 * k + 2] = C[k].T
    for i in range(B):
        d = oracle.of_solver(solver, i)
        order = np.concatenate([np.arange(d.offset[plan.symbolic.block_id(s, k, 0)], d.offset[plan.symbolic.block_id(s, k, 0)] + w)
                                for s, w in ((p, 2), (q, 3)) for k in range(E)])
        np.testing.assert_allclose(d.H[np.ix_(order, order)], H, atol=1e-6)


def test_bad_input_names_the_term_and_the_argument():
    B, S = 2, 4
    o = br.blocks(3, instances=B, frames=S, name="o")
    robot = br.Articulation(parent=(-1, 0), dof_width=(1, 1))
    u = br.tangents(robot, instances=B)
    x = br.twists(u)
    C = np.zeros((B, S - 1, 3, 3), np.float32)
    prob = br.Problem()
    cases = [
        (br.coupling(o[:, :-1], o[:, 2:], C), ValueError, "pairs block k of 'a' with block k of 'b'"),
        (br.coupling(o[:, 1:], o[:, 1:], C), ValueError, "couples a block with itself"),
        (br.coupling(u.dofs[[0]], u.dofs[[1]], np.zeros((1, 1), np.float32)), ValueError, "is a dof slice"),
        (br.coupling(x[[0]], x[[1]], np.zeros((6, 6), np.float32)), ValueError, "is a twist slice"),
        (br.coupling(o[:, :-1], o[:, 1:], np.zeros((B, S - 1, 3, 2), np.float32)), ValueError, "must end in (3, 3)"),
        (br.coupling(o[:, :-1], o[:, 1:], np.zeros((B + 1, S - 1, 3, 3), np.float32)), ValueError, "does not fit"),
        (br.coupling(o[:, :-1], o[:, 1:], np.zeros((S - 1, 3, 3), np.int32)), TypeError, "expected a float array"),
    ]
    for term, exc, message in cases:
        with pytest.raises(exc, match=message.replace("(", r"\(").replace(")", r"\)")):
            prob.add(term, name="bad")
        assert not prob.terms, "nothing is recorded on error"
    with pytest.raises(TypeError, match="take no bindings"):
        prob.add(br.coupling(o[:, :-1], o[:, 1:], C), a=o)


def test_step_blocks_refuses_what_it_cannot_read(rng):
    prob, o, D, C = build(rng, 2, 4, 2)
    solver = compile_variant(br.plan(prob, PLAN_ORDERS["chrono"](o)), "serial", False)
    solver.factor()
    step = solver.solve(rhs=wp.zeros(2 * 4 * 2, dtype=wp.float32, device=DEVICE), on=o)
    with pytest.raises(ValueError, match="pass a free block set"):
        step.blocks(o[:, 1:])
    with pytest.raises(ValueError, match="'other' are not in this problem"):
        step.blocks(br.blocks(2, instances=2, frames=4, name="other"))
    with pytest.raises(ValueError, match=r"out must be a float32 wp.array of shape \(2, 4, 1, 2\)"):
        step.blocks(o, out=wp.zeros((2, 8), dtype=wp.float32, device=DEVICE))
