"""``SolverSteelBranch`` (Newton's SolverSteel with the factor, the unconstrained solve and the responses
``Y = H^-1 J^T`` of its articulation groups generated) against native SolverSteel with identical options:
five substeps from the same state on the smoke scene (Newton's bundled quadruped and a free box) and
ANYmal-C standing, each substep's responses, diagonals, row counts, impulses and joint velocities within
2e-4 of native's (relative to max(1, max |native|)), branch bitwise repeatable as native is on the CPU; the
inertia problem equals Steel's ``H + diag(R)`` and its solves the float64 oracle; the drop-in signature;
bad input refused before any launch."""

from __future__ import annotations

import functools
import inspect

import newton
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE

from newton_branch import registry
from newton_branch.adapters import contact
from newton_branch.adapters.contact import SolverSteelBranch, gate
from newton_branch.apps import worlds

SUBSTEPS, DT = 5, 1.0 / 200.0
STEEL = newton.solvers.SolverSteel
ROWS = 64  # articulation_constraint_max: the standing scenes' feet need more than Steel's default 32


@functools.cache
def _scene(name: str):
    if name == "smoke":
        return worlds.standing_worlds("quadruped.urdf", 2, boxes=1, device=DEVICE)
    return worlds.standing_worlds("anymal", 2, device=DEVICE)


CUDA = wp.get_device(DEVICE).is_cuda
LOCAL = "Steel's paired / local small-world solves own these worlds' rows"
# the scene whose articulations the adapter replaces on the test device: on CUDA Steel's local small-world
# solves own the smoke scene's worlds (a 10-dof quadruped and a free box), so there it is the ANYmal
SERVED = "anymal" if CUDA else "smoke"


def _solver(cls, scene, **options):
    """``cls`` on the scene (native: ``SolverSteel`` pinned to its dense path, the plan the adapter replaces)
    with Steel's ordered row reservation (``deterministic=RUN_TO_RUN``): with a deterministic collision pipeline
    a solver run twice is bit for bit repeatable on CUDA too, and two solvers on the same contacts hold their
    rows in the same slots, so the gate compares the impulses and joint velocities as well (on the CPU, where
    Steel's atomics run in order anyway, the same ordered path runs)."""
    options.setdefault("deterministic", wp.DeterministicMode.RUN_TO_RUN)
    make = contact.native_dense if cls is STEEL else cls
    return make(scene.model, articulation_constraint_max=ROWS, **options)


def _substeps(scene, **options):
    """Five substeps of native and branch (``options``), each substep of both from the same state
    (native's trajectory, from the scene's start) and contacts of the deterministic pipeline: per substep
    ``(native, branch)`` arrays (``gate.lockstep``; see there why from one state)."""
    native, ours = _solver(STEEL, scene), _solver(SolverSteelBranch, scene, **options)
    return native, ours, gate.lockstep(native, ours, scene, SUBSTEPS, DT, deterministic=True)


def _assert_gated(pairs, what):
    """Every substep within the gate with the rows in the same slots on both sides (``RUN_TO_RUN``): the
    impulses and joint velocities, which depend on Steel's sweep order and history, gated too."""
    for k, (native, ours) in enumerate(pairs):
        passed, why, _ = gate.compare_substep(native, ours)
        assert passed and why == "every array within the gate", f"{what}, substep {k}: {why}"


def _assert_close(pairs, what):
    for k, (native, ours) in enumerate(pairs):
        passed, why, _ = gate.compare_substep(native, ours)
        assert passed, f"{what}, substep {k}: {why}"


CONFIGS = [("dense", "levels", False), ("dense", "serial", True), ("tree", "levels", False), ("tree", "fused", False)]


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["smoke", "anymal"])
@pytest.mark.parametrize("order,schedule,specialize", CONFIGS, ids=[f"{o}-{s}{'+specialize' if p else ''}" for o, s, p in CONFIGS])
def test_branch_substeps_match_native(scene_name, order, schedule, specialize):
    scene = _scene(scene_name)
    options = {"order": order, "schedule": schedule, "specialize": specialize}
    if scene_name == "smoke" and CUDA:  # Steel's CUDA local solves own these worlds: nothing to replace, and it says so
        ours = _solver(SolverSteelBranch, scene, **options)
        assert ours.replaced == [] and set(ours.native_groups.values()) == {LOCAL}, ours.native_groups
        return
    native, ours, pairs = _substeps(scene, **options)
    assert ours.replaced == [int(s) for s in native._size_groups if s != 6 or scene_name != "smoke"]
    assert any(np.abs(n["impulses"]).max(initial=0.0) > 1e-3 for n, _ in pairs), "the scene makes no contact impulses"
    _assert_gated(pairs, f"{scene_name} {order}/{schedule}")
    again = _substeps(scene, **options)[2]  # both bitwise repeatable (RUN_TO_RUN, a deterministic pipeline)
    for k, (first, second) in enumerate(zip(pairs, again)):
        for who, a, b in (("native", first[0], second[0]), ("branch", first[1], second[1])):
            for key in a:
                assert np.array_equal(a[key], b[key]), f"{who} run-to-run, substep {k}: {key} differs"


@pytest.mark.slow
def test_two_native_solvers_pass_the_gate_whatever_their_row_order(rng):
    """Two ``SolverSteel`` instances (Steel's default, atomic row reservation: on CUDA the rows land in other
    slots): the gate passes them, also bit for bit with one side's rows permuted within each world and other
    values in the free-body rows' absent halves (Steel leaves a slot's previous row there), and fails a
    planted 1e-3 error in the responses."""
    from test_contact_gate import permuted, stale

    scene = _scene(SERVED)
    native, other = (contact.native_dense(scene.model, articulation_constraint_max=ROWS) for _ in range(2))
    pairs = gate.lockstep(native, other, scene, SUBSTEPS, DT)
    assert any(n["count"].sum() > 0 for n, _ in pairs)
    assert SERVED != "smoke" or any(n["free_count"].sum() > 0 for n, _ in pairs), "the smoke scene's box makes free-body rows"
    passed, why, _ = gate.verdict(pairs)
    assert passed, why
    assert any((n["free_bodies"] < 0).any() for n, _ in pairs) or SERVED != "smoke", "the box makes no ground rows"
    shuffled = [(n, stale(permuted(o, rng), rng)) for n, o in pairs]
    assert gate.verdict(shuffled)[0]
    if not CUDA:  # the CPU's two solvers hold their rows in one order: bit for bit through the pairing
        assert gate.verdict(shuffled, tolerance=0.0)[0], gate.verdict(shuffled, tolerance=0.0)[1]
    n, o = shuffled[-1]
    o["Y"][int(rng.integers(len(o["Y"]))), 0] += np.float32(1e-3 * max(1.0, float(np.abs(n["Y"]).max())))
    ok, reason, _ = gate.verdict(shuffled)
    assert not ok and reason.startswith(f"substep {SUBSTEPS}: Y differs"), reason


def test_lockstep_steps_both_solvers_from_one_history():
    """``gate.copy_history``: two native solvers whose friction patches and warm starts parted (one ran
    substeps of its own from a pushed state) step apart from one state; with native's history copied onto
    the other first (what ``gate.lockstep`` does before every substep) they step bit for bit alike. Both
    reserve their rows in order (``RUN_TO_RUN``), so the rows sit in the same slots and the gate compares the
    impulses, joint velocities and impulse sums, which the history moves (with atomic reservation on CUDA the
    rows land in other slots and those go ungated: the history would pass unseen)."""
    scene = _scene(SERVED)
    native, other = (_solver(STEEL, scene) for _ in range(2))
    (s0, s1), control, pipeline, contacts = scene.substep_buffers(deterministic=True)
    pushed = s0.joint_qd.numpy()
    pushed[:] += 0.5
    for solver, qd in ((native, None), (other, pushed)):
        state = scene.substep_buffers()[0][0]
        if qd is not None:
            state.joint_qd.assign(qd)
        for _ in range(3):
            pipeline.collide(state, contacts)
            solver.step(state, s1, control, contacts, DT)
            state.assign(s1)
    history = {k: a.numpy() for k, a in gate.history_arrays(native).items()}
    assert any(k.startswith("_friction_patches.") for k in history) and any(k.startswith("_ws_") for k in history), sorted(history)
    theirs = {k: a.numpy() for k, a in gate.history_arrays(other).items()}
    assert history.keys() == theirs.keys()
    assert any(not np.array_equal(history[k], theirs[k]) for k in history), "the pushed substeps left another history"

    def one_substep(copy: bool):
        if copy:
            gate.copy_history(native, other)
        state, out = scene.substep_buffers()[0]
        pipeline.collide(state, contacts)
        arrays = []
        for solver in (native, other):
            saved = {k: a.numpy() for k, a in gate.history_arrays(solver).items()}
            solver.step(state, out, control, contacts, DT)
            arrays.append(gate.substep_arrays(solver, out, contacts))
            for k, a in gate.history_arrays(solver).items():  # back to the history before this substep
                a.assign(saved[k])
        return gate.compare_substep(*arrays, tolerance=0.0)

    passed, why, _ = one_substep(copy=False)
    assert not passed and "not gated" not in why, f"another history, another substep (the impulses gated): {why}"
    after = gate.history_arrays(other)
    gate.copy_history(native, other)
    assert all(np.array_equal(a.numpy(), history[k]) for k, a in after.items())
    passed, why, _ = one_substep(copy=True)
    assert passed and why == "every array within the gate", why


@pytest.mark.slow
@pytest.mark.skipif(CUDA, reason="on CUDA Steel's local solves own the smoke scene (nothing replaced); the standing ANYmal is chaotic free-running")
def test_free_running_substeps_stay_close_to_native():
    """Free-running (each solver from its own last state) on the smoke scene, five substeps: what the
    paper's gate asks of a whole run; the standing ANYmal is chaotic enough to part by 1e-4 (see
    ``gate.lockstep``)."""
    scene = _scene("smoke")
    runs = []
    for cls, options in ((STEEL, {}), (SolverSteelBranch, {"order": "dense", "schedule": "levels"})):
        solver = _solver(cls, scene, **options)
        (s0, s1), control, pipeline, contacts = scene.substep_buffers()
        steps = []
        for _ in range(SUBSTEPS):
            pipeline.collide(s0, contacts)
            solver.step(s0, s1, control, contacts, DT)
            s0, s1 = s1, s0
            steps.append(gate.substep_arrays(solver, s0, contacts))
        runs.append(steps)
    _assert_close(list(zip(*runs)), "smoke free-running")


def _body_inertia_H(group) -> np.ndarray:
    """``(n, s, s)``: ``sum_b A_b^T I_b A_b + diag(R + K)`` in float64 from the group's gathered arrays."""
    inertia = group.inertia.numpy().astype(np.float64)  # (n, bodies, 6, 6)
    S = group.subspace.numpy().astype(np.float64)  # (n, s, 6)
    robot = group.group.robot
    n, s = group.n_instances, robot.n_dofs
    H = np.zeros((n, s, s))
    for i in range(n):
        for b in range(robot.n_bodies):
            A = np.zeros((6, s))
            v = b
            while v >= 0:
                lo = robot.dof_start[v]
                A[:, lo:lo + robot.dof_width[v]] = S[i, lo:lo + robot.dof_width[v]].T
                v = robot.parent[v]
            H[i] += A.T @ inertia[i, b] @ A
        H[i] += np.diag(group.diagonal.numpy()[i].astype(np.float64))
    return H


@pytest.mark.parametrize("order", ["dense", "tree"])
def test_inertia_problem_is_steels_matrix_and_solves_match_the_float64_oracle(order, rng):
    """After a substep: the group's ``H`` equals Steel's ``H_by_size + diag(R)`` of a native solver on the
    same state: the dense plan's is Steel's own CRBA ``H`` (filled for the group) plus the armature; the tree
    plan's, assembled in float64 from the gathered inertias, subspaces and diagonal, matches it while Steel's
    CRBA skipped the group (its ``H_by_size`` stays zero). The branch ``Y`` rows and accelerations equal the
    float64 solves with that ``H`` (poisoned first)."""
    scene = _scene(SERVED)
    native, solver, _ = _substeps(scene, order=order, schedule="levels")
    size = solver.replaced[0]
    group = solver._branch_groups[size]
    n, s = group.n_instances, size
    steel_H = native._H_by_size[size].numpy().astype(np.float64) + np.stack([np.diag(r) for r in native._R_by_size[size].numpy()])
    if order == "dense":
        assert group.steel_mass and solver._H_by_size[size].numpy().any(), "Steel's CRBA should fill the dense-plan group's H"
        H = group.mass.numpy()[:, 0].astype(np.float64)
    else:
        assert not group.steel_mass and not solver._H_by_size[size].numpy().any(), "Steel's CRBA filled the tree-plan group's H"
        H = _body_inertia_H(group)
    np.testing.assert_allclose(H, steel_H, rtol=1e-5, atol=1e-5 * np.abs(steel_H).max())
    # the responses of fresh random rows, and accelerations of a random tau, against float64
    J = rng.standard_normal((n, ROWS, s)).astype(np.float32)
    J_arr = wp.array(J, dtype=wp.float32, device=DEVICE)
    Y_arr = wp.full((n, ROWS, s), np.nan, dtype=wp.float32, device=DEVICE)
    counts = wp.array(np.full(native._constraint_count.shape, ROWS, np.int32), dtype=wp.int32, device=DEVICE)
    group.solve_responses(J_arr, Y_arr, counts, solver._art_to_world)
    want = np.linalg.solve(H, np.swapaxes(J, 1, 2).astype(np.float64))  # (n, s, K)
    np.testing.assert_allclose(Y_arr.numpy(), np.swapaxes(want, 1, 2), rtol=2e-4, atol=2e-4 * np.abs(want).max())
    tau = rng.standard_normal(scene.model.joint_dof_count).astype(np.float32)
    qdd = wp.full(scene.model.joint_dof_count, np.nan, dtype=wp.float32, device=DEVICE)
    group.solve_accelerations(wp.array(tau, dtype=wp.float32, device=DEVICE), qdd, solver._dynamics_art_active)
    dof_map = group.group.dof_map
    want = np.linalg.solve(H, tau[dof_map][..., None].astype(np.float64))[..., 0]
    got = qdd.numpy()[dof_map]
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=2e-4 * np.abs(want).max())
    other = np.setdiff1d(np.arange(len(tau)), dof_map.ravel())
    assert np.isnan(qdd.numpy()[other]).all(), "wrote dofs outside the group"


def test_in_place_dof_views_and_world_row_counts_equal_the_gathered_paths(rng):
    """The group reads Steel's ``tau`` and writes its ``qdd`` through strided views where its dofs lie at one
    stride per instance (the smoke scene: the quadruped's 18 of each world's 24), and takes Steel's per-world row
    counts as its own where instance ``i`` is alone in world ``i``; bit for bit what the gather and scatter
    launches they replace give (forced here), and the other dofs untouched."""
    scene = _scene(SERVED)
    solver = _substeps(scene, order="dense", schedule="levels")[1]
    group = solver._branch_groups[solver.replaced[0]]
    assert group.dof_stride == (int(group.group.dof_map[0, 0]), int(scene.model.joint_dof_count // group.n_instances))
    assert group.one_per_world
    n, s = group.n_instances, group.group.robot.n_dofs
    tau = wp.array(rng.standard_normal(scene.model.joint_dof_count).astype(np.float32), device=DEVICE)
    J = wp.array(rng.standard_normal((n, ROWS, s)).astype(np.float32), device=DEVICE)
    counts = wp.array(rng.integers(1, ROWS, n).astype(np.int32), device=DEVICE)
    results = []
    for stride, alone in ((group.dof_stride, True), (None, False)):
        group.dof_stride, group.one_per_world = stride, alone
        qdd = wp.full(scene.model.joint_dof_count, np.nan, dtype=wp.float32, device=DEVICE)
        Y = wp.full((n, ROWS, s), np.nan, dtype=wp.float32, device=DEVICE)
        group.solve_accelerations(tau, qdd, solver._dynamics_art_active)
        group.solve_responses(J, Y, counts, solver._art_to_world)
        results.append((qdd.numpy(), Y.numpy()))
    (qdd_view, Y_view), (qdd_gather, Y_gather) = results
    np.testing.assert_array_equal(qdd_view, qdd_gather)
    np.testing.assert_array_equal(Y_view, Y_gather)
    other = np.setdiff1d(np.arange(scene.model.joint_dof_count), group.group.dof_map.ravel())
    assert len(other) and np.isnan(qdd_view[other]).all() and not np.isnan(qdd_view[group.group.dof_map]).any()
    assert contact.inertia._dof_stride(np.array([[0, 1], [3, 4], [5, 6]])) is None  # not one stride: the gather path
    assert contact.inertia._dof_stride(np.array([[2, 3], [6, 7], [10, 11]])) == (2, 4)


def test_signature_is_steels_then_the_adapters_own():
    steel = [(p.name, p.kind, p.default) for p in inspect.signature(STEEL.__init__).parameters.values()]
    ours = [(p.name, p.kind, p.default) for p in inspect.signature(SolverSteelBranch.__init__).parameters.values()]
    assert ours[: len(steel)] == steel
    assert [p[0] for p in ours[len(steel):]] == ["order", "schedule", "schedule_options", "specialize", "tuning_cache"]
    assert registry.get("contact", "branch") is SolverSteelBranch and registry.get("contact", "native") is STEEL


def test_bad_input_fails_before_any_launch(monkeypatch):
    scene = _scene("smoke")
    launches = []
    monkeypatch.setattr(wp, "launch", lambda *a, **k: launches.append(a))
    with pytest.raises(ValueError, match="order='banded'; choose one of tree, dense"):
        SolverSteelBranch(scene.model, order="banded")
    with pytest.raises(ValueError, match="schedule 'warp'"):
        SolverSteelBranch(scene.model, schedule="warp")
    with pytest.raises(ValueError, match=r"schedule_options \['tile'\]"):
        SolverSteelBranch(scene.model, schedule_options={"tile": 4})
    with pytest.raises(NotImplementedError, match="'propagation' takes order='tree'"):
        SolverSteelBranch(scene.model, order="dense", articulated_contact_response="propagation")  # asked for: refused
    with pytest.raises(TypeError):
        SolverSteelBranch(scene.model, no_such_option=1)
    with pytest.raises(ValueError, match="worlds=0"):
        worlds.standing_worlds("quadruped.urdf", 0)
    assert not launches
    monkeypatch.setattr(contact.steel._newton, "OVERRIDDEN_STAGES", {"_stage2_cholesky_loop": ("self", "size", "stream")})
    with pytest.raises(RuntimeError, match="SolverSteel._stage2_cholesky_loop is"):
        SolverSteelBranch(scene.model)


def test_auto_resolves_per_group_through_the_tuning_cache_and_runs(tmp_path):
    """``order="auto"``/``schedule="auto"``: each replaced group's configuration comes from ``tuning.choose``
    (the cache's winner for the group's structure, else the rule: dense/levels), the report says which and
    why, and a substep from the same state passes the gate against native."""
    from newton_branch.tuning.cache import TuningCache, cell_key

    scene = _scene(SERVED)
    path = tmp_path / "tuning.json"
    ruled = _solver(SolverSteelBranch, scene, order="auto", schedule="auto", tuning_cache=path)
    report = ruled.report()
    assert ruled.replaced and ruled.configuration.name == report["configuration"] == "dense/levels", report
    for group in report["replaced"]:
        assert (group["configuration"], group["source"]) == ("dense/levels", "rule") and "no tuned cell" in group["why"], group
    group = ruled._branch_groups[ruled.replaced[0]]
    tc = TuningCache(path)
    tc.record({"key": cell_key(group.choice["structure"], group.n_instances, None, scene.model.device), "winner": "tree/levels",
               "winner_ms": 1.0, "candidates": [{"configuration": "tree/levels", "ms": 1.0, "gate_passed": True},
                                                {"configuration": "dense/paths", "ms": 2.0, "gate_passed": True}]})
    tc.save()
    tuned = _solver(SolverSteelBranch, scene, order="auto", schedule="auto", tuning_cache=path)
    chosen = tuned._branch_groups[ruled.replaced[0]]
    assert (chosen.config.name, chosen.choice["source"]) == ("tree/levels", "tuned") and str(path) in chosen.choice["why"]
    within = _solver(SolverSteelBranch, scene, order="dense", schedule="auto", tuning_cache=path)
    assert within._branch_groups[ruled.replaced[0]].config.name == "dense/paths"
    pairs = gate.lockstep(_solver(STEEL, scene), tuned, scene, 2, DT)
    _assert_gated(pairs, "auto (tuned tree/levels)")
    with pytest.raises(ValueError, match="schedule 'warp'"):
        SolverSteelBranch(scene.model, order="auto", schedule="warp")
    with pytest.raises(ValueError, match=r"\+specialize needs"):
        SolverSteelBranch(scene.model, order="auto", schedule="levels", specialize=True)


def _two_link_model(second: str):
    """Two articulations of 2 dofs each: a chain (world - revolute - revolute) and, with ``second="fork"``, a fixed
    base with two revolute children (another tree), with ``"chain"`` a second chain (the same tree)."""
    builder = newton.ModelBuilder()
    for kind in ("chain", second):
        base = builder.add_link(mass=1.0)
        joints = [builder.add_joint_revolute(-1, base, axis=(0, 0, 1)) if kind == "chain" else builder.add_joint_fixed(-1, base)]
        a = builder.add_link(mass=1.0)
        joints.append(builder.add_joint_revolute(base, a, axis=(0, 1, 0)))
        if kind == "fork":
            b = builder.add_link(mass=1.0)
            joints.append(builder.add_joint_revolute(base, b, axis=(1, 0, 0)))
        builder.add_articulation(joints)
    return builder.finalize(device=DEVICE)


def test_groups_it_cannot_serve_stay_native_and_say_why():
    same = SolverSteelBranch(_two_link_model("chain"))
    assert same.replaced == [2] and same.native_groups == {}
    mixed = SolverSteelBranch(_two_link_model("fork"))
    assert mixed.replaced == [] and "mixed size group" in mixed.native_groups[2]
    smoke = _scene("smoke").model
    interval = SolverSteelBranch(smoke, update_mass_matrix_interval=2)
    assert interval.replaced == [] and all("update_mass_matrix_interval=2" in r for r in interval.native_groups.values())
    report = interval.report()
    assert report["replaced"] == [] and {g["size"] for g in report["native"]} == {18, 6}


PROPAGATION = {"articulated_contact_response": "propagation", "propagation_cached_response": False}


@pytest.mark.parametrize("schedule,specialize", [("levels", False), ("serial", True), pytest.param("fused", False, marks=pytest.mark.slow)],
                         ids=["tree-levels", "tree-serial+specialize", "tree-fused"])
def test_branch_substeps_match_native_under_propagation(schedule, specialize):
    """The tree plan under ``articulated_contact_response="propagation"``: five substeps against native Steel
    with the same options (its tree walk, no cached responses) pass the gate on the dense and propagation
    rows, the active bodies and their exact and split responses, the impulses and joint velocities; the
    replaced group serves the propagation plan (its responses and the impulse propagation)."""
    scene = _scene(SERVED)
    native = _solver(STEEL, scene, **PROPAGATION)
    ours = _solver(SolverSteelBranch, scene, order="tree", schedule=schedule, specialize=specialize, **PROPAGATION)
    assert ours.replaced and sorted(ours._propagation_groups) == ours.replaced, (ours.replaced, ours.native_groups)
    pairs = gate.lockstep(native, ours, scene, SUBSTEPS, DT)
    assert any(len(n["prop_active"]) >= 4 and np.abs(n["prop_impulses"]).max(initial=0.0) > 1e-3 for n, _ in pairs), \
        "the scene makes no propagation contacts"
    assert any(not np.array_equal(n["response"], n["response_split"]) for n, _ in pairs), "no joint is split: the split is untested"
    _assert_gated(pairs, f"propagation tree/{schedule}")


def _without_steels_body_list(solver):
    """``solver`` as Steel builds it on CUDA, planted on the CPU: its tiled tree kernels need no list of active
    bodies and the adapter turns the cached responses off, so ``_propagation_needs_body_map`` is unset and Steel
    never fills ``_propagation_body_count`` / ``_propagation_body_list`` (under ordered rows neither its
    per-world body index, ``_propagation_world_bodies``)."""
    solver._propagation_needs_body_map = False
    solver._propagation_world_bodies = None
    return solver


def test_propagation_without_steels_body_list_passes_the_gate():
    """The branch groups under ``"propagation"`` with Steel's active-body list never filled (what Steel does
    on CUDA, ``_without_steels_body_list``): the responses come from the propagation rows themselves, and five
    substeps pass the gate against native (whose list the CPU fills). At 89bb7c0 the adapter read Steel's
    empty list, computed no response and the effective masses became ``1 / cfm`` (CUDA: ``prop_eff_mass
    differs by 2.67e+05``)."""
    scene = _scene(SERVED)
    native = _solver(STEEL, scene, **PROPAGATION)
    ours = _without_steels_body_list(_solver(SolverSteelBranch, scene, order="tree", schedule="levels", **PROPAGATION))
    pairs = gate.lockstep(native, ours, scene, SUBSTEPS, DT)
    assert not ours._propagation_body_count.numpy().any(), "the plant left Steel's body list filled"
    assert all(len(n["prop_active"]) >= 4 for n, _ in pairs), "the scene makes no propagation contacts"
    _assert_gated(pairs, "propagation without Steel's body list")


def test_the_default_order_is_auto_so_code_written_for_steel_runs_unchanged():
    """``SolverSteelBranch(model, **steel_options)`` with no option of its own (how Newton's code and tests call
    ``SolverSteel``): ``order="auto"``, the dense plan under ``"immediate"`` (no tuned cell: the rule's
    dense/levels) and the tree plan serving the propagation plan under ``"propagation"``."""
    scene = _scene(SERVED)
    assert inspect.signature(SolverSteelBranch.__init__).parameters["order"].default == "auto"
    immediate = SolverSteelBranch(scene.model, articulation_constraint_max=ROWS)
    assert immediate.replaced and immediate.configuration.name == "dense/levels", immediate.report()
    assert all(g["source"] == "rule" for g in immediate.report()["replaced"])
    propagation = SolverSteelBranch(scene.model, articulation_constraint_max=ROWS, articulated_contact_response="propagation")
    assert propagation.configuration.order == "tree" and sorted(propagation._propagation_groups) == propagation.replaced
    assert propagation._propagation_cached_response is False
    assert (propagation.order, propagation.schedule, propagation.specialize) == ("tree", "levels", False)
    with pytest.warns(newton.NewtonDeprecationWarning, match="propagation_colored") as caught:  # Steel's prerelease spelling
        colored = SolverSteelBranch(scene.model, articulation_constraint_max=ROWS, articulated_contact_response="propagation_colored")
    assert caught[0].filename == __file__, caught[0].filename  # Steel's warning, attributed to the caller
    assert colored.articulated_contact_response == "propagation" and colored.configuration.order == "tree" and colored._propagation_groups


def test_propagation_refuses_what_reads_steels_own_tree_factor():
    """Rows refined from Steel's articulated-body factor (``propagation_same_articulation_rows``) keep the
    groups native and say why; ``order="auto"`` under propagation is the tree plan."""
    scene = _scene(SERVED)
    refine = SolverSteelBranch(scene.model, articulation_constraint_max=ROWS, order="tree", propagation_same_articulation_rows=True,
                               **PROPAGATION)
    assert refine.replaced == [] and all("same_articulation" in r for r in refine.native_groups.values())
    auto = SolverSteelBranch(scene.model, articulation_constraint_max=ROWS, order="auto", schedule="levels",
                             articulated_contact_response="propagation")
    assert auto.configuration.order == "tree" and auto._propagation_cached_response is False


def _com_shift(c) -> np.ndarray:
    """``T`` with ``x_com = T x_origin``: ``[[I, -[c]x], [0, I]]`` (``c`` Steel's ``_propagation_body_com_rel``)."""
    T = np.eye(6)
    T[:3, 3:] = -np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    return T


@functools.cache
def _propagation_pair():
    """Steel under ``"propagation"`` (no cached responses: the tree walk) and the adapter's tree plan, each
    one substep from the served scene's start (so on the same state and ``H``)."""
    scene = _scene(SERVED)
    model = scene.model
    steel = STEEL(model, articulation_constraint_max=ROWS, articulated_contact_response="propagation", propagation_cached_response=False)
    ours = SolverSteelBranch(model, articulation_constraint_max=ROWS, order="tree", schedule="levels")
    for solver in (steel, ours):
        (s0, s1), control, pipeline, contacts = scene.substep_buffers()
        pipeline.collide(s0, contacts)
        solver.step(s0, s1, control, contacts, DT)
    return steel, ours


def _active_bodies(steel, ours):
    """Per instance of the replaced group: ``(instance, global bodies, local bodies)`` of the bodies on Steel's
    propagation rows (``gate.active_bodies``: Steel's own list is not filled on CUDA)."""
    group = ours._branch_groups[ours.replaced[0]]
    active = gate.propagation_arrays(steel, len(steel._constraint_count.numpy()))["prop_active"]
    for i, art in enumerate(group.group.articulations):
        world = int(ours._art_to_world.numpy()[art])
        bodies = [int(b) for w, b in active if w == world and b in group.group.body_map[i]]
        yield i, bodies, [int(np.flatnonzero(group.group.body_map[i] == b)[0]) for b in bodies]


def _split_weights(steel, group) -> np.ndarray:
    """``(instances, dofs)``: Steel's mass-split count of each dof's joint (``_propagation_joint_split``, at least 1)."""
    split, body_to_joint = steel._propagation_joint_split.numpy(), steel._body_to_joint.numpy()
    robot = group.group.robot
    w = np.ones((group.n_instances, robot.n_dofs), dtype=np.float32)
    for i in range(group.n_instances):
        for d, (b, _) in enumerate(robot.dof_body):
            w[i, d] = max(1, int(split[body_to_joint[group.group.body_map[i, b]]]))
    return w


def test_response_blocks_are_steels_exact_and_split_propagation_responses():
    """The tree plan's ``Solver.response_blocks`` of the inertia problem, moved from the articulation origin
    to each body's centre of mass (``T R T^T``), equal Steel's exact per-body responses ``(A M^-1 A^T)_bb``
    of its propagation plan (``_propagation_body_response``) at the active bodies, and with ``split=``
    Steel's joint split counts its mass-split responses (``_propagation_body_response_split``), on the same
    state: the tree plan's response blocks under ``articulated_contact_response="propagation"``."""
    steel, ours = _propagation_pair()
    group = ours._branch_groups[ours.replaced[0]]
    exact = steel._propagation_body_response.numpy().astype(np.float64)
    split = steel._propagation_body_response_split.numpy().astype(np.float64)
    com = steel._propagation_body_com_rel.numpy().astype(np.float64)
    weights = wp.array(_split_weights(steel, group), device=DEVICE)
    assert weights.numpy().max() > 1, "no joint is shared by two row-bearing bodies: the split is the exact response"
    checked = 0
    for i, active, local in _active_bodies(steel, ours):
        blocks, splits = (a.numpy()[i].astype(np.float64) for a in group.solver.response_blocks(group.x, bodies=local, split=weights))
        for b, block, block_split in zip(active, blocks, splits):
            T = _com_shift(com[b])
            for what, got, want in (("exact", block, exact[b]), ("split", block_split, split[b])):
                np.testing.assert_allclose(T @ got @ T.T, want, rtol=2e-4, atol=2e-4 * np.abs(want).max(), err_msg=f"{what}, body {b}")
            checked += 1
    assert checked >= 4, f"only {checked} active bodies (the feet of each world should be)"


def test_impulse_propagation_is_one_column_solve(rng):
    """Steel's per-iteration impulse propagation (``_propagation_propagate_impulses``: the articulated-body
    walk ``dqd = M^-1 sum_b A_b^T p_b`` into ``v_out``) equals one ``Solver.solve(rhs=, on=x)`` of the tree
    plan with the wrenches moved to the articulation origin (``T^T p``), for random impulses on the active
    bodies (seed printed on failure)."""
    steel, ours = _propagation_pair()
    group = ours._branch_groups[ours.replaced[0]]
    com = steel._propagation_body_com_rel.numpy().astype(np.float64)
    impulses = np.zeros(steel._propagation_body_impulses.shape, dtype=np.float32)
    wrenches = np.zeros((group.n_instances, group.group.robot.n_bodies, 6), dtype=np.float32)
    for i, active, local in _active_bodies(steel, ours):
        for b, k in zip(active, local):
            impulses[b] = rng.normal(size=6).astype(np.float32)
            wrenches[i, k] = _com_shift(com[b]).T @ impulses[b]
    assert np.abs(impulses).max() > 0
    before = steel._v_out.numpy().copy()
    steel._propagation_body_impulses.assign(impulses)
    steel._propagation_propagate_impulses()
    dqd = steel._v_out.numpy() - before
    step = group.solver.solve(rhs=wp.array(wrenches.reshape(group.n_instances, -1), device=DEVICE), on=group.x)
    ours_dqd = -step.dofs(group.u).numpy()
    for i in range(group.n_instances):
        want = dqd[group.group.dof_map[i]]
        np.testing.assert_allclose(ours_dqd[i], want, rtol=2e-4, atol=2e-4 * max(1.0, np.abs(want).max()), err_msg=f"instance {i}")
