"""Plans executed in float64 (newton_branch.reference) reproduce the dense oracle's step.

Random trees, problems and orders (the strategy of test_plan_property), fresh random numbers per
example: SPD slot quadratics, random X_b and S_b. Every unknown and every recovered twist is
compared, and a singular H is flagged at the front whose pivot fails.
"""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from test_plan_property import build, cases

import newton_branch as br
from newton_branch import oracle
from newton_branch.plan import symbolic
from newton_branch.reference import executor as reference


def random_numbers(sym, seed):
    rng = np.random.default_rng(seed)
    slot_H, slot_g = [], []
    for s in range(sym.n_sources):
        w = sym.src_width[s]
        A = rng.standard_normal((w, w))
        slot_H.append(A @ A.T / w + 0.1 * np.eye(w))
        slot_g.append(rng.standard_normal(w))
    cache = {}

    def factor(kind, key, body, frame):
        k = (kind, key, body, frame)
        if k not in cache:
            if kind == "X":
                cache[k] = np.eye(6) + 0.3 * rng.standard_normal((6, 6))
            else:
                cache[k] = rng.standard_normal((6, sym.ranges[key].set.robot.dof_width[body]))
        return cache[k]

    return slot_H, slot_g, factor


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_plans_solve_like_the_dense_oracle(case):
    prob, order = build(case)
    plan = br.plan(prob, order)
    sym = plan.symbolic
    slot_H, slot_g, factor = random_numbers(sym, case["seed"])
    dense = oracle.dense_system(sym, slot_H, slot_g, factor)
    z = dense.step()
    got = reference.execute(plan, slot_H, slot_g, factor)
    assert got.failed == []
    scale = np.abs(z).max() + 1e-12
    for blk in range(sym.n_blocks):
        if sym.kinds[blk] == "twist" or sym.widths[blk]:
            np.testing.assert_allclose(got.blocks[blk], dense.block(z, blk), rtol=1e-7, atol=1e-8 * scale)


def test_singular_front_is_flagged():
    robot = br.Articulation(parent=(-1, 0, 1), dof_width=(1, 1, 1))
    u = br.tangents(robot)
    x = br.twists(u)
    from newton_branch.apps.problems import reach

    prob = br.Problem()
    prob.add(reach, b=x[1], target=np.zeros(3, np.float32), offset=(0.0, 0.0, 0.0))
    prob.add(br.damping(u[[0, 1]]))  # body 2: no term at all, so H is singular there
    plan = br.plan(prob, br.order.tree(u))
    slot_H, slot_g, factor = random_numbers(plan.symbolic, 3)
    assert not oracle.dense_system(plan.symbolic, slot_H, slot_g, factor).is_positive_definite()
    got = reference.execute(plan, slot_H, slot_g, factor)
    assert got.failed == [0]  # the front of u[body2] comes first in postorder
    assert plan.report().warnings and "u[body2]" in plan.report().warnings[0]


def test_g1_plans_solve_like_the_dense_oracle(g1):
    from newton_branch.apps.problems import ik_problem

    for frames in (None, 8):
        ik = ik_problem(g1, frames=frames)
        sym = symbolic.of(ik.problem)
        slot_H, slot_g, factor = random_numbers(sym, 11)
        dense = oracle.dense_system(sym, slot_H, slot_g, factor)
        z = dense.step()
        orders = [br.order.tree(ik.u), br.order.dense(ik.u)]
        if frames:
            orders += [br.order.frames(ik.u, time="chrono"), br.order.frames(ik.u, time="cyclic")]
        for order in orders:
            got = reference.execute(br.plan(ik.problem, order), slot_H, slot_g, factor)
            for blk in range(sym.n_blocks):
                if sym.kinds[blk] == "twist" or sym.widths[blk]:
                    np.testing.assert_allclose(got.blocks[blk], dense.block(z, blk), rtol=1e-8, atol=1e-10)
