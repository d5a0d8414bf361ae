"""Objectives as plug-ins (``newton_branch.adapters.ik.BranchObjective``): a user-defined objective's rows
against finite differences of its residual in Newton's own optimizer (autodiff and analytic paths),
IKOptimizerBranch with it against native IKOptimizerLM (autodiff) at matched accuracy, the collision
objectives, and bad input caught before any kernel launch."""

from __future__ import annotations

from pathlib import Path

import newton.ik
import numpy as np
import pytest
import warp as wp
from conftest import assert_gate_against_native, load_script, loaded
from test_ik_adapter import G1_LINKS, _random_pose, _targets

import newton_branch as br
from newton_branch.adapters import ik
from newton_branch.newton_ik import objective

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _example(name):
    return load_script(f"examples/{name}.py")


look_at = _example("look_at")


def _native_rows(model, objectives, q, mode):
    """Newton's ``IKOptimizerLM``: residuals ``(n, rows)`` at ``q`` and its Jacobian ``(n, rows, dofs)`` in ``mode``."""
    opt = newton.ik.IKOptimizerLM(model, len(q), objectives, jacobian_mode=mode)
    qa = wp.array(q, dtype=wp.float32, device=model.device)
    r = opt._compute_residuals(qa).numpy().copy()
    J = opt._jacobian_at(opt._ctx_solver(qa)).numpy().copy()
    return r, J


def _fd_rows(model, objectives, q, dofs, h=2e-3):
    """Central differences of Newton's residual vector along the coordinates of scalar ``dofs``."""
    coord = ik.dof_coordinates(model)
    opt = newton.ik.IKOptimizerLM(model, len(q), objectives, jacobian_mode="analytic")
    cols = []
    for d in dofs:
        qp, qm = q.copy(), q.copy()
        qp[:, coord[d]] += h
        qm[:, coord[d]] -= h
        rp = opt._compute_residuals(wp.array(qp, dtype=wp.float32, device=model.device)).numpy().copy()
        rm = opt._compute_residuals(wp.array(qm, dtype=wp.float32, device=model.device)).numpy().copy()
        cols.append((rp.astype(np.float64) - rm) / (2 * h))
    return np.stack(cols, axis=-1)


def _scalar_dofs(model):
    full = br.Articulation.from_newton(model)
    return [d for b in range(full.n_bodies) if full.joint_types[b] in ik.SCALAR_JOINTS
            for d in range(full.dof_start[b], full.dof_start[b] + full.dof_width[b])]


def test_user_objective_rows_equal_finite_differences(rng):
    """The look-at example's rows, by Newton's autodiff (through forward kinematics) and analytic paths,
    equal central differences of its residual on the UR10 at random poses."""
    model = loaded("ur10").model
    n = 3
    q = _random_pose(model, rng, n)
    targets = rng.uniform([-1.0, -1.0, 0.2], [1.0, 1.0, 1.0], (n, 3)).astype(np.float32)
    obj = look_at.IKObjectiveLookAt("wrist_3_link", (0.0, 1.0, 0.0), wp.array(targets, dtype=wp.vec3, device=model.device), weight=2.0)
    fd = _fd_rows(model, [obj], q, range(model.joint_dof_count))
    for mode in ("autodiff", "analytic"):
        r, J = _native_rows(model, [obj], q, mode)
        assert r.shape == (n, 3) and np.all(np.isfinite(r)) and np.abs(r).max() > 1e-2
        err = np.abs(J - fd).max()
        assert err < 2e-3 * max(1.0, np.abs(fd).max()), f"{mode}: rows differ from finite differences by {err:.2e}"


def test_collision_rows_equal_finite_differences(rng):
    """Both collision objectives' rows (autodiff and analytic) equal central differences where active,
    on the G1's scalar joints (every row active: margin 2 m). One sphere per checked link, off the body
    origin: with several, the closest pair can change within a difference step (a kink of the min)."""
    model = loaded("g1").model
    n = 2
    q = _random_pose(model, rng, n, spread=0.3)
    links = ("left_wrist_yaw_link", "right_wrist_yaw_link", "left_elbow_link", "pelvis", "left_wrist_roll_link", "torso_link", "right_elbow_link")
    one = {link: [(0.05, -0.02, 0.03, 0.04)] for link in links}
    selfc = ik.IKObjectiveSelfCollision(model, [("left_wrist_yaw_link", "right_wrist_yaw_link"), ("left_elbow_link", "pelvis"),
                                                ("left_wrist_roll_link", "torso_link")], margin=2.0, weight=3.0, spheres=one)
    world = ik.IKObjectiveWorldCollision(model, [(0.3, 0.2, 0.9, 0.1), (0.2, -0.3, 0.6, 0.3, -0.2, 0.9, 0.05)], margin=2.0,
                                         links=["left_wrist_yaw_link", "right_elbow_link"], spheres=one)
    dofs = _scalar_dofs(model)
    for obj in (selfc, world):
        fd = _fd_rows(model, [obj], q, dofs)
        for mode in ("autodiff", "analytic"):
            r, J = _native_rows(model, [obj], q, mode)
            assert np.all(r > 0), f"{type(obj).__name__}: every row should be active with margin 2 m"
            err = np.abs(J[..., dofs] - fd).max()
            assert err < 2e-3 * max(1.0, np.abs(fd).max()), f"{type(obj).__name__} {mode}: rows differ from finite differences by {err:.2e}"


def _look_case(model, links, rng, n):
    pos, _ = _targets(model, links, _random_pose(model, rng, n, spread=0.5))
    targets = (pos[:, 0] + rng.uniform(-0.6, 0.6, (n, 3))).astype(np.float32)
    return pos, targets


@pytest.mark.slow
@pytest.mark.parametrize("name,links,link", [("ur10", ["wrist_3_link"], "wrist_3_link"), ("g1", G1_LINKS, "left_wrist_yaw_link")])
def test_user_objective_matched_accuracy_against_native_autodiff(name, links, link, rng):
    """IKOptimizerBranch (inside IKSolverBranch) with the look-at objective against native IKSolver
    (IKOptimizerLM, autodiff Jacobians) from the same 17 starts: branch solves every problem native
    solves but at most one, and the gate (positions, limits, cost) holds on the problems both solve."""
    model = loaded(name).model
    n = 6
    pos, targets = _look_case(model, links, rng, n)
    seed = int(rng.integers(1 << 30))

    def run(solver, **kw):
        look = look_at.IKObjectiveLookAt(link, (1.0, 0.0, 0.0), wp.array(targets, dtype=wp.vec3, device=model.device), weight=0.3)
        return ik.solve(model, links, pos, solver=solver, rng_seed=seed, extra_objectives=[look], **kw)

    branch = run("branch")
    native = run("native", jacobian_mode="autodiff")
    assert native.solver.jacobian_mode == newton.ik.IKJacobianType.AUTODIFF
    assert_gate_against_native(model, links, pos, None, branch.joint_q, branch.costs, native.joint_q, native.costs)


ARM_PAIRS = [(f"left_{a}", f"right_{b}") for a in ("elbow_link", "wrist_roll_link", "wrist_pitch_link", "wrist_yaw_link")
             for b in ("elbow_link", "wrist_roll_link", "wrist_pitch_link", "wrist_yaw_link")]


def _crossed_targets(model, rng, n):
    """Wrist targets with the arms crossed in front of the torso (left hand right of the right hand), 13 cm
    apart (+-2.5 cm). Measured over 42 seeds of 8 problems: every free solve has a pair inside the margin and
    every kept solve clears it; at 10 cm the kept solve missed on 2 of 40 seeds, at 16 cm the free solve
    routed the arms apart on 1 of 42 (CI seed 1763310359)."""
    pelvis = ik.forward_kinematics(model, model.joint_q.numpy()[None])[0, 0, :3]
    base = pelvis + np.array([0.28, 0.0, 0.2])
    left = base + np.array([0.0, -0.065, 0.0]) + rng.uniform(-0.025, 0.025, (n, 3))
    right = base + np.array([0.0, 0.065, 0.0]) + rng.uniform(-0.025, 0.025, (n, 3))
    return np.stack([left, right], axis=1).astype(np.float32)


@pytest.mark.slow
def test_self_collision_keeps_crossed_arms_apart(rng):
    """Random G1 wrist targets that make the arms cross: without the self-collision objective some
    checked pair ends closer than its margin; with it every checked pair's clearance is above the
    margin minus 1 mm in the solved poses."""
    model = loaded("g1").model
    links = ["left_wrist_yaw_link", "right_wrist_yaw_link"]
    n = 8
    pos = _crossed_targets(model, rng, n)
    margin = 0.02
    selfc = ik.IKObjectiveSelfCollision(model, ARM_PAIRS, margin=margin, weight=20.0)
    seed = int(rng.integers(1 << 30))
    free = ik.solve(model, links, pos, solver="branch", rng_seed=seed)
    kept = ik.solve(model, links, pos, solver="branch", rng_seed=seed, extra_objectives=[selfc])
    d_free = selfc.clearances(ik.forward_kinematics(model, free.joint_q))
    d_kept = selfc.clearances(ik.forward_kinematics(model, kept.joint_q))
    assert d_free.min() < margin - 1e-3, f"the targets should make the arms collide without the objective (min clearance {d_free.min():.4f} m)"
    worst = np.unravel_index(np.argmin(d_kept), d_kept.shape)
    assert d_kept.min() >= margin - 1e-3, (f"problem {worst[0]}: pair {selfc.link_names[worst[1]]} at {d_kept.min() * 1e3:.2f} mm, "
                                           f"margin {margin * 1e3:.0f} mm")


@pytest.mark.slow
def test_world_collision_keeps_links_outside_an_obstacle(rng):
    """A sphere between the G1's hand and its target: with the world objective every checked link
    sphere stays outside it (clearance above the margin minus 1 mm), where the solve without it enters."""
    model = loaded("g1").model
    links = ["left_wrist_yaw_link"]
    n = 4
    q = _random_pose(model, rng, n, spread=0.3)
    pos, _ = _targets(model, links, q)
    body = br.Articulation.from_newton(model).body_index("left_wrist_yaw_link")
    elbow = ik.forward_kinematics(model, q)[:, br.Articulation.from_newton(model).body_index("left_elbow_link"), :3]
    centre = 0.5 * (elbow + pos[:, 0]).mean(axis=0)
    obstacle = (*centre, 0.06)
    world = ik.IKObjectiveWorldCollision(model, [obstacle], margin=0.01, weight=20.0, links=["left_elbow_link", "left_wrist_roll_link",
                                                                                           "left_wrist_pitch_link", "left_wrist_yaw_link"])
    assert body in [b for b, _ in world.items]
    seed = int(rng.integers(1 << 30))
    free = ik.solve(model, links, pos, solver="branch", rng_seed=seed)
    kept = ik.solve(model, links, pos, solver="branch", rng_seed=seed, extra_objectives=[world])
    d_free = world.clearances(ik.forward_kinematics(model, free.joint_q))
    d_kept = world.clearances(ik.forward_kinematics(model, kept.joint_q))
    assert d_free.min() < 0.0, f"without the objective the arm should pass through the obstacle (min clearance {d_free.min():.4f} m)"
    assert d_kept.min() >= 0.01 - 1e-3, f"min clearance {d_kept.min() * 1e3:.2f} mm with the objective"


def test_bad_objectives_fail_before_any_launch(monkeypatch):
    """Arguments that do not match the residual's samples, values of the wrong shape, an unknown link
    in a collision pair or binding: a clear error naming the item, and no kernel launched."""
    model = loaded("ur10").model
    launched = []
    monkeypatch.setattr(wp, "launch", lambda *a, **k: launched.append(a))
    monkeypatch.setattr(wp, "launch_tiled", lambda *a, **k: launched.append(a))
    with pytest.raises(TypeError, match=r"parameter 'b' is annotated br.Body but is bound to Dofs"):
        ik.BranchObjective(look_at.look_at, b=ik.Dofs(0), axis=(1.0, 0.0, 0.0), target=(0.0, 0.0, 1.0))
    with pytest.raises(TypeError, match=r"missing binding for 'target'"):
        ik.BranchObjective(look_at.look_at, b="wrist_3_link", axis=(1.0, 0.0, 0.0))
    with pytest.raises(TypeError, match=r"has no parameter 'goal'"):
        ik.BranchObjective(look_at.look_at, b="wrist_3_link", axis=(1.0, 0.0, 0.0), target=(0, 0, 1.0), goal=1.0)
    with pytest.raises(TypeError, match=r"parameter 'axis' is a value \(wp.vec3\) but is bound to Links"):
        ik.BranchObjective(look_at.look_at, b="wrist_3_link", axis=ik.Links(3), target=(0, 0, 1.0))
    bad_shape = ik.BranchObjective(look_at.look_at, b="wrist_3_link", axis=(1.0, 0.0), target=(0, 0, 1.0))
    with pytest.raises(ValueError, match=r"parameter 'axis' \(wp.vec3\): shape \(2,\) does not fit"):
        ik.IKOptimizerBranch(model, 2, [bad_shape])
    bad_link = ik.BranchObjective(look_at.look_at, b="no_such_link", axis=(1.0, 0.0, 0.0), target=(0, 0, 1.0))
    with pytest.raises(ValueError, match=r"parameter 'b': link 'no_such_link'"):
        ik.IKOptimizerBranch(model, 2, [bad_link])
    with pytest.raises(ValueError, match=r"pair 1: link 'left_hand_link'"):
        ik.IKObjectiveSelfCollision(model, [("wrist_3_link", "upper_arm_link"), ("left_hand_link", "forearm_link")])
    with pytest.raises(ValueError, match=r"obstacle 0"):
        ik.IKObjectiveWorldCollision(model, [(0.0, 0.0, 1.0)])

    @br.residual
    def on_tangent(t: br.Tangent) -> float:
        return t.value[0]

    with pytest.raises(TypeError, match=r"IK objectives sample links \(br.Body\) and dofs \(br.Dof\)"):
        ik.BranchObjective(on_tangent, t=ik.Links(1))
    assert launched == []


def test_objectives_group_into_terms_on_distinct_samples():
    """Items of one residual share a term while their samples are distinct (a block slice names a block
    once), so position objectives on distinct links are one term, as before the rewrite."""
    model = loaded("g1").model
    selfc = ik.IKObjectiveSelfCollision(model, ARM_PAIRS[:6], margin=0.02)
    items = selfc.bind(model)
    terms = objective.group_terms([(items, 0)], np.ones(model.joint_dof_count, bool))
    for t in terms:
        for name in ("a", "b"):
            el = t.elements(name)
            assert len(set(el.tolist())) == len(el)
    assert sum(t.E for t in terms) == 6
    assert sorted(np.concatenate([t.rows() for t in terms]).tolist()) == list(range(6))
    pos = np.zeros((2, 4, 3), np.float32)
    objs = ik.make_objectives(model, G1_LINKS, pos, limit_weight=None)
    bound = [(ik.as_branch_objective(o, model).bind(model), 3 * k) for k, o in enumerate(objs)]
    (term,) = objective.group_terms(bound, np.ones(model.joint_dof_count, bool))
    assert term.E == 4 and term.rows().tolist() == [0, 3, 6, 9]


def test_look_at_example_runs():
    """``examples/look_at.py`` (a user-defined objective in under 40 lines) solves its problems."""
    res = look_at.main(["--batch", "2"])
    assert res.costs.shape == (2,) and np.all(res.costs < 1e-8)
    assert len((EXAMPLES / "look_at.py").read_text().splitlines()) < 60
    source = (EXAMPLES / "look_at.py").read_text()
    objective = source[source.index("@br.residual"): source.index("def main")]
    assert len([line for line in objective.splitlines() if line.strip()]) < 40


@pytest.mark.slow
def test_g1_obstacle_example_keeps_its_clearances():
    """``examples/g1_obstacle.py``: both hands reach beside the ball with the arms apart and outside it."""
    _, d_self, d_world, err = _example("g1_obstacle").main(["--batch", "2"])
    assert np.all(d_self >= 0.02 - 1e-3) and np.all(d_world >= 0.02 - 1e-3), (d_self, d_world)
    assert np.median(err) < 5e-3
