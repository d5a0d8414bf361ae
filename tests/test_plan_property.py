"""Property tests over random trees, problems and orders.

Every plan is checked against an independent symbolic model, a dense boolean block graph of the
lifted system on which SUBSTITUTE rewires the twist's neighbours onto its parent and joint and
ELIMINATE is one step of dense symbolic (supernodal) Cholesky; and every recipe is checked
numerically: with random ``X_b``, ``S_b`` and unknowns, the entries of each source reproduce its
slot's values from the blocks they name.
"""

from __future__ import annotations

import numpy as np
import warp as wp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import newton_branch as br
from newton_branch.apps.problems import reach, smooth
from newton_branch.plan.order import SUBSTITUTE


@br.residual
def relative(a: br.Body, b: br.Body) -> wp.vec3:
    return br.position(a, wp.vec3(0.0)) - br.position(b, wp.vec3(0.0))


@br.residual
def marker(b: br.Body, o: br.Tangent) -> wp.vec3:
    return br.position(b, wp.vec3(0.0)) + wp.vec3(o.value[0], 0.0, 0.0)


@st.composite
def cases(draw):
    n = draw(st.integers(1, 9))
    parent = [-1] + [draw(st.integers(-1, b - 1)) for b in range(1, n)]
    width = [draw(st.sampled_from([6, 1, 0, 3])) if parent[b] < 0 else draw(st.sampled_from([1, 1, 2, 0, 3, 6])) for b in range(n)]
    if sum(width) == 0:
        width[0] = 1
    frames = draw(st.sampled_from([None, None, 2, 3, 5]))
    return dict(
        parent=parent,
        width=width,
        frames=frames,
        has_x=draw(st.booleans()),
        reach=draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True)),
        pair=draw(st.none() | st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda p: p[0] != p[1])),
        smooth=draw(st.booleans()),
        free=draw(st.none() | st.tuples(st.integers(1, 4), st.integers(0, n - 1))),
        order=draw(st.sampled_from(["tree", "dense", "frames-chrono", "frames-cyclic", "split"])),
        free_first=draw(st.booleans()),
        seed=draw(st.integers(0, 2**31 - 1)),
    )


def build(case):
    robot = br.Articulation(parent=tuple(case["parent"]), dof_width=tuple(case["width"]))
    T = case["frames"]
    u = br.tangents(robot, frames=T)
    x = br.twists(u, X=np.zeros(1) if case["has_x"] else None)
    prob = br.Problem()
    lead = ((T,) if T else ()) + (len(case["reach"]),)
    prob.add(reach, b=x[case["reach"]], target=np.zeros(lead + (3,), np.float32), offset=(0.0, 0.0, 0.0))
    if case["pair"]:
        a, b = case["pair"]
        prob.add(relative, a=x[a], b=x[b])
    if case["smooth"] and T and robot.n_dofs:
        prob.add(smooth, a=u.dofs[:, :-1], b=u.dofs[:, 1:], inv_dt=30.0)
    prob.add(br.damping(u, weight=1e-2))
    o = None
    if case["free"]:
        w, body = case["free"]
        o = br.blocks(w, frames=T, name="o")
        prob.add(marker, b=x[body], o=o[0])
        prob.add(br.damping(o, weight=1e-2))
    kind = case["order"]
    if kind.startswith("frames") and not T:
        kind = "dense"
    if kind == "tree":
        order = br.order.tree(u)
    elif kind == "dense":
        order = br.order.dense(u)
    elif kind == "split":  # tree over the first frames, dense over the rest
        k = (T or 1) // 2
        order = br.order.dense(u) if k == 0 else br.order.tree(u[:, :k]) + br.order.dense(u[:, k:])
    else:
        order = br.order.frames(u, time=kind.split("-")[1])
    if o is not None:
        order = (br.order.eliminate(o) + order) if case["free_first"] else (order + br.order.eliminate(o))
    return prob, order


def reference(sym, order):
    """Block-graph symbolic elimination: per front (V, sep) and nnz(L)."""
    n = sym.n_blocks
    A = np.zeros((n, n), bool)
    for es in sym.src_entries:
        blocks = [e[2] for e in es]
        A[np.ix_(blocks, blocks)] = True
    w = np.asarray(sym.widths)
    fronts, nnz = [], 0
    for _, op, payload in order.actions(sym):
        if op == SUBSTITUTE:
            xb = payload
            if A[xb].any():
                nbrs = [j for j in np.flatnonzero(A[xb]) if j != xb]
                new = [b for b in (sym.twist_parent[xb], sym.twist_tangent[xb]) if b >= 0]
                for i in new:
                    A[i, nbrs] = A[nbrs, i] = True
                A[np.ix_(new, new)] = True
            A[xb, :] = A[:, xb] = False
        else:
            V = list(payload)
            sep = set(np.flatnonzero(A[V].any(axis=0))) - set(V)
            ne, ns = int(w[V].sum()), int(w[list(sep)].sum()) if sep else 0
            nnz += ne * (ne + 1) // 2 + ne * ns
            fronts.append((frozenset(V), frozenset(sep)))
            s = list(sep)
            A[np.ix_(s, s)] = True
            A[V, :] = A[:, V] = False
    return fronts, nnz


def check_recipes(plan, seed):
    """Each original source's entries rebuild its slot from the named blocks (random X, S, u)."""
    sym = plan.symbolic
    rng = np.random.default_rng(seed)
    value = {}
    for r in sym.ranges.values():
        s = r.set
        for t in range(r.n_frames):
            for e in range(r.n_elements):
                blk = r.base + t * r.n_elements + e
                if s.kind != "twist":
                    value[blk] = rng.standard_normal(sym.widths[blk])
    factors = {}

    def factor(f, frame):
        key = (f, frame)
        if key not in factors:
            kind, skey, body = f
            cols = 6 if kind == "X" else sym.ranges[skey].set.robot.dof_width[body]
            factors[key] = rng.standard_normal((6, cols))
        return factors[key]

    frame_of = {}
    for r in sym.ranges.values():
        for t in range(r.n_frames):
            for e in range(r.n_elements):
                frame_of[r.base + t * r.n_elements + e] = t
    for xr in (r for r in sym.ranges.values() if r.set.kind == "twist"):
        robot = xr.set.robot
        for t in range(xr.n_frames):
            for b in robot.postorder[::-1]:
                blk = xr.base + t * xr.n_elements + b
                p, ub = sym.twist_parent[blk], sym.twist_tangent[blk]
                v = np.zeros(6)
                if p >= 0:
                    v += (factor(("X", xr.set.key, b), t) if xr.set.has_frame_change else np.eye(6)) @ value[p]
                if ub >= 0:
                    v += factor(("S", xr.set.key, b), t) @ value[ub]
                value[blk] = v

    def chain_matrix(chain, frame, cols):
        E = np.eye(6) if chain else np.eye(cols)
        for f in plan.chain_factors(chain):
            E = E @ factor(f, frame)
        return E

    for s in range(sym.n_sources):
        slot = np.concatenate([value[e[2]][e[3]:e[4]] for e in sym.src_entries[s]])
        rebuilt = np.zeros_like(slot)
        for lo, hi, blk, c0, c1, ch in plan.source_entries[s]:
            if ch == 0:
                rebuilt[lo:hi] += value[blk][c0:c1]
            else:
                rebuilt[lo:hi] += chain_matrix(ch, frame_of[blk], c1 - c0) @ value[blk][c0:c1]
        np.testing.assert_allclose(rebuilt, slot, rtol=1e-9, atol=1e-9)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases())
def test_random_plans_match_the_symbolic_cholesky(case):
    prob, order = build(case)
    plan = br.plan(prob, order)
    sym = plan.symbolic

    # every unknown is eliminated exactly once, every twist substituted once
    eliminated = [b for f in plan.fronts for b in f.eliminated]
    unknowns = [b for b in range(sym.n_blocks) if sym.kinds[b] != "twist" and sym.widths[b]]
    assert sorted(eliminated) == unknowns
    assert sorted(plan.recoveries.twist) == [b for b in range(sym.n_blocks) if sym.kinds[b] == "twist"]

    ref_fronts, ref_nnz = reference(sym, order)
    assert [(frozenset(f.eliminated), frozenset(f.separator)) for f in plan.fronts] == ref_fronts
    assert plan.nnz_L == ref_nnz

    # internal consistency: sep = blocks touched by F's final recipes, minus V; messages consumed by the parent
    for f in plan.fronts:
        touched = {e[2] for s in f.sources for e in plan.source_entries[s]}
        assert touched - set(f.eliminated) == set(f.separator)
        if f.parent >= 0:
            assert f.message in plan.fronts[f.parent].sources
            assert plan.fronts[f.parent].level > f.level
        else:  # a root front: nothing in its separator but twists fixed to the world (identically zero)
            zero = {r.twist for r in plan.recoveries if r.front < 0}
            assert set(f.separator) <= zero
    check_recipes(plan, case["seed"])
    check_flops(plan)


def check_flops(plan):
    """The report's flop counts equal a direct count over every front and source recipe."""
    sym = plan.symbolic

    def factor_cost(factor):
        kind, key, body = factor
        return 2 * 6 * (6 if kind == "X" else sym.ranges[key].set.robot.dof_width[body])

    assembly = 0
    for s, es in enumerate(plan.source_entries):
        w = sym.src_width[s] if s < sym.n_sources else plan.fronts[plan.source_producer[s]].n_s
        for lo, hi, _, c0, c1, ch in es:
            assembly += w * sum(factor_cost(f) for f in plan.chain_factors(ch)) + 2 * (c1 - c0) * (hi - lo)
            for *_, d0, d1, _ in es:
                assembly += 2 * (c1 - c0) * (hi - lo) * (d1 - d0)
    factor = sum(f.n_e**3 // 3 + f.n_e**2 * f.n_s + f.n_e * f.n_s * (f.n_s + 1) for f in plan.fronts)
    phases = plan.report().flops_by_phase
    assert phases["assembly"] == assembly
    assert phases["factor"] == factor
    assert plan.report().flops == sum(phases.values())
