"""The background compile (runtime/background.py, runtime/staged.py, tuning.compile_bound.quick_configuration):
no first solve waits for a slow cold compile; the chosen configuration takes over once another process has
compiled it into Warp's kernel cache; a failed or killed compile keeps the quick one, warns once, and leaves
no half-written cache entry.

The H1 tests run ``tests/background_h1.py`` in processes of their own on fresh kernel caches (the timing needs
a cold compile, which this process, sharing modules with the other tests, cannot give). The others use a plan
no other test builds, in a fresh kernel cache folder of this process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import warnings

import newton.ik
import numpy as np
import pytest
import warp as wp
from conftest import DEVICE, ROOT, assert_gate_against_native, loaded

import newton_branch as br
from newton_branch.adapters import ik
from newton_branch.apps.problems import reach
from newton_branch.runtime import background, modules
from newton_branch.runtime.background import Build, Unsendable
from newton_branch.runtime.staged import Staged
from newton_branch.tuning import compile_bound
from newton_branch.tuning.configs import Configuration

SCRIPT = ROOT / "tests" / "background_h1.py"
ATTEMPTS = 3  # timing runs of each mode at most: a loaded machine slows one run, rarely three


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    """This process's kernel cache moved to an empty folder, and compile="background" served as asked."""
    cache = tmp_path / "kernels"
    cache.mkdir()
    wp.init()  # first: Warp's start would put its version below a folder set before it
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(cache))
    monkeypatch.delenv(background.ENV, raising=False)
    return cache


@pytest.fixture
def late_landing(monkeypatch):
    """The compiling process starts 3 s late: a test that reads what happens before the switch sees it."""
    monkeypatch.setattr(background, "CHILD", "import time\ntime.sleep(3)\n" + background.CHILD)


def _problem(rng, widths, B=3):
    """A reach + limit + damping problem on a chain of ``widths`` (a plan no other test compiles) at ``B`` instances."""
    from test_solver import build_problem

    robot = br.Articulation(parent=tuple(range(-1, len(widths) - 1)), dof_width=tuple(widths))
    prob, u, x, a = build_problem(robot, B, None, rng, [len(widths) - 1])
    return prob, u, br.plan(prob, br.order.tree(u))


def _steps(solver, u) -> np.ndarray:
    out = wp.zeros((solver.B, u.robot.n_dofs), dtype=wp.float32, device=DEVICE)
    solver.linearize()
    solver.step().dofs(u, out=out)
    return out.numpy()


def _builds(plan):
    final = Build("tree/serial+specialize", plan, "serial", specialize=True)
    quick = Build("tree/levels", plan, "levels")
    return final, quick


# -- the mechanism, on a small plan -------------------------------------------------------------------------


def test_compile_keyword_is_checked_before_anything_compiles(monkeypatch):
    monkeypatch.delenv(background.ENV, raising=False)
    with pytest.raises(ValueError, match=r"compile='later'; choose 'background'.*or 'wait'"):
        background.mode_of("later", "IKOptimizerBranch")
    assert background.mode_of("background", "x") == "background" and background.mode_of("wait", "x") == "wait"
    monkeypatch.setenv(background.ENV, "wait")
    assert background.mode_of("background", "x") == "wait"
    monkeypatch.setenv(background.ENV, "sometimes")
    with pytest.raises(ValueError, match="NEWTON_BRANCH_COMPILE='sometimes'"):
        background.mode_of("background", "x")
    model = loaded("ur10").model
    objectives = ik.make_objectives(model, ["wrist_3_link"], np.zeros((1, 1, 3), np.float32))

    def refuse(*a, **k):
        raise AssertionError("a kernel launched before the keyword was checked")

    monkeypatch.setattr(wp, "launch", refuse)
    monkeypatch.delenv(background.ENV)
    for cls, n in ((ik.IKOptimizerBranch, 1), (ik.IKSolverBranch, 1)):
        with pytest.raises(ValueError, match="compile='later'"):
            cls(model, n, objectives, compile="later")


def test_a_problem_goes_to_another_process_by_value_and_by_name(rng):
    """Arrays by value (dtype, shape, device), residual terms by module and name; a term that cannot be imported
    by name is refused, naming it."""
    prob, u, plan = _problem(rng, (1, 2, 1))
    again_prob, again_plan = __import__("pickle").loads(background.dumps((prob, plan)))
    assert again_plan.fronts == plan.fronts and again_plan.layout == plan.layout
    term = again_prob.terms[0]
    assert term.term is reach and term.bindings["target"].shape == prob.terms[0].bindings["target"].shape
    pose_a, pose_b = again_prob.terms[0].bindings["b"].base.pose, prob.terms[0].bindings["b"].base.pose
    assert pose_a.dtype == pose_b.dtype == wp.transform and str(pose_a.device) == str(pose_b.device)
    np.testing.assert_array_equal(pose_a.numpy(), pose_b.numpy())

    @br.residual
    def local(d: br.Dof, lo: float) -> float:
        return d.q + d.value - lo

    prob.add(local, d=u.dofs[:1], lo=0.0)
    with pytest.raises(Unsendable, match=r"residual 'local' \(test_background_compile\..*local\) cannot be imported by name"):
        background.dumps(prob)


def test_quick_configuration_by_the_compile_model():
    """The first of the pool (fastest first) that compiles within QUICK_COMPILE_S or is cached; none where the
    final one compiles that fast itself or nothing qualifies."""
    serial = Configuration("tree", "serial", True)
    levels, fused = Configuration("tree", "levels"), Configuration("tree", "fused", True)
    never = lambda c: False  # noqa: E731
    assert compile_bound.front_compile_seconds(levels, None, True) == compile_bound.TABLE_DRIVEN_COMPILE_S
    assert compile_bound.front_compile_seconds(fused, None, True) is None  # tile schedules: not modelled
    big = lambda order: br.plan(*_chain_problem(60))  # noqa: E731 - a long chain: its serial kernel compiles for minutes
    small = lambda order: br.plan(*_chain_problem(2))  # noqa: E731
    assert compile_bound.front_compile_seconds(serial, big, True) > compile_bound.QUICK_COMPILE_S
    got, why = compile_bound.quick_configuration(serial, [serial, fused, levels], big, never, cuda=True)
    assert got == levels and "compile cold in about 5 s" in why
    got, why = compile_bound.quick_configuration(serial, [serial, fused, levels], big, lambda c: c == fused, cuda=True)
    assert got == fused and "kernel cache" in why
    assert compile_bound.quick_configuration(serial, [fused], big, never, cuda=True)[0] is None
    got, why = compile_bound.quick_configuration(serial, [levels], small, never, cuda=True)
    assert got is None and "compiled at construction" in why


def _chain_problem(n):
    robot = br.Articulation(parent=tuple(range(-1, n - 1)), dof_width=(1,) * n)
    u = br.tangents(robot, instances=1)
    x = br.twists(u)
    prob = br.Problem()
    prob.add(reach, b=x[[n - 1]], target=np.zeros((1, 1, 3), np.float32), offset=(0.0, 0.0, 0.0))
    prob.add(br.damping(u, weight=1.0))
    return prob, br.order.tree(u)


def test_staged_solves_at_once_then_switches_to_the_compiled_configuration(fresh_cache, rng):
    """The quick configuration serves while another process compiles the final one's own module; the first poll
    after it lands switches (callbacks told once), and both give the oracle's steps (same factorization)."""
    prob, u, plan = _problem(rng, (1, 2, 1, 2, 1, 2, 1))
    final, quick = _builds(plan)
    seen = []
    staged = Staged("test", prob, DEVICE, final, "background", lambda cached: (quick, "table-driven"))
    staged.on_switch(lambda old, new: seen.append((old, new)))
    assert (staged.configuration, staged.pending, staged.state) == ("tree/levels", "tree/serial+specialize", "compiling")
    assert staged.job is not None and not any(m.name.startswith("nb_serial_") for m, _ in modules.solver_modules(staged.solver))
    first = _steps(staged.solver, u)
    assert staged.wait(timeout=300), staged.report()
    assert (staged.configuration, staged.pending, staged.state, seen) == ("tree/serial+specialize", None, "switched", [("tree/levels", "tree/serial+specialize")])
    report = staged.report()
    assert report["first"] == "tree/levels" and report["final"] == "tree/serial+specialize" and report["error"] is None
    assert 0 < report["background_compile_s"] <= report["switched_after_s"], report
    assert staged.solver.specialized and all(not m["compiled"] for m in staged.solver.module_loads)  # read from the cache
    np.testing.assert_allclose(_steps(staged.solver, u), first, rtol=2e-4, atol=2e-5)
    from test_solver import oracle_steps

    want, _, _ = oracle_steps(staged.solver, u)
    np.testing.assert_allclose(first, np.stack([w[0] for w in want]), rtol=2e-3, atol=2e-4)
    assert not staged.poll() and seen == [("tree/levels", "tree/serial+specialize")]  # once


def test_two_solvers_of_one_structure_share_one_compiling_process(fresh_cache, rng):
    """Module hashes do not depend on the batch: a second solver of the same structure at another batch size, started
    while the first one's process runs, gets that process; once it has ended, a new one starts."""
    builds = []
    for B in (2, 5):
        prob, u, plan = _problem(rng, (2, 1, 1, 2, 1, 1, 2), B=B)
        solver = _builds(plan)[0].compile(prob, DEVICE, load=False)
        builds.append((prob, _builds(plan)[0], [(m.name, bd) for m, bd in modules.missing(solver)]))
    assert builds[0][2] == builds[1][2] and builds[0][2]
    first = background.start(*builds[0][:2], DEVICE, builds[0][2])
    second = background.start(*builds[1][:2], DEVICE, builds[1][2])
    assert second is first and first.poll() is None
    assert first.wait(300) == 0 and first.result()["ok"] and second.result() is first.result()
    again = background.start(*builds[1][:2], DEVICE, builds[1][2])
    assert again is not first
    again.stop()


def test_staged_uses_cached_modules_at_once(fresh_cache, rng):
    """A final configuration whose modules are in the kernel cache is loaded at once: nothing compiles elsewhere."""
    prob, u, plan = _problem(rng, (2, 1, 2, 1, 2))
    final, quick = _builds(plan)
    final.compile(prob, DEVICE)  # its modules into the (fresh) cache, and loaded here
    staged = Staged("test", prob, DEVICE, final, "background", lambda cached: pytest.fail("no quick configuration needed"))
    assert (staged.configuration, staged.state, staged.job, staged.first) == ("tree/serial+specialize", "cached", None, "tree/serial+specialize")
    assert staged.wait(0) and staged.report()["background_compile_s"] is None


def test_a_failed_background_compile_keeps_the_quick_configuration_and_warns_once(fresh_cache, monkeypatch, rng):
    """A planted compile error in the other process (a compiler flag clang refuses): the quick configuration stays,
    one warning, the reason in the report, every step still solved."""
    real = background.warp_settings
    monkeypatch.setattr(background, "warp_settings", lambda: {**real(), "cpu_compiler_flags": "-mllvm=-no-such-option"})
    prob, u, plan = _problem(rng, (1, 1, 2, 2, 1, 1))
    final, quick = _builds(plan)
    staged = Staged("test", prob, DEVICE, final, "background", lambda cached: (quick, "table-driven"))
    first = _steps(staged.solver, u)
    with pytest.warns(RuntimeWarning, match=r"background compile of tree/serial\+specialize failed .*CPU kernel build failed") as caught:
        assert not staged.wait(timeout=300)
        assert not staged.poll()
    assert len([w for w in caught if issubclass(w.category, RuntimeWarning)]) == 1
    report = staged.report()
    assert (report["state"], report["configuration"], report["pending"]) == ("failed", "tree/levels", None)
    assert "CPU kernel build failed" in report["error"] and "failed, so it stays" in report["why"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not staged.poll()  # warned once
    np.testing.assert_allclose(_steps(staged.solver, u), first, rtol=1e-6, atol=1e-7)


def test_a_killed_background_compile_leaves_no_cache_entry(fresh_cache, monkeypatch, rng):
    """The other process killed while it compiles (as soon as its build folder appears, before the quick
    configuration is built): no cache folder of that module (Warp moves a module in whole), its build folder
    removed, the quick configuration kept; compiling the final one here afterwards works."""
    seen = {}
    real = background.start

    def start_then_kill(*args, **kwargs):
        job = real(*args, **kwargs)
        mark = f"_p{job.process.pid}_t"
        for _ in range(30000):  # until its build folder appears (a compile under way), at most ~5 minutes
            seen["building"] = [e for e in os.listdir(fresh_cache) if mark in e]
            if seen["building"] or job.process.poll() is not None:
                break
            time.sleep(0.01)
        job.process.kill()
        job.process.wait()
        seen["after"], seen["mark"] = sorted(os.listdir(fresh_cache)), mark
        return job

    monkeypatch.setattr(background, "start", start_then_kill)
    prob, u, plan = _problem(rng, (1, 2, 2, 1, 1, 2) * 3)
    final, quick = _builds(plan)
    staged = Staged("test", prob, DEVICE, final, "background", lambda cached: (quick, "table-driven"))
    assert seen["building"], f"the other process never started compiling: {staged.job.log_tail()}"
    entry = seen["building"][0].split(seen["mark"])[0]  # the module's cache folder: wp_<module>_<hash>
    assert entry not in seen["after"] and not (fresh_cache / entry).exists(), seen
    with pytest.warns(RuntimeWarning, match="was killed"):
        assert not staged.poll()
    assert staged.state == "failed" and staged.configuration == "tree/levels" and "killed" in staged.report()["error"]
    assert not [e for e in os.listdir(fresh_cache) if seen["mark"] in e]  # its build folder removed
    solver = final.compile(prob, DEVICE)  # the cache is whole: the module compiles here and loads
    np.testing.assert_allclose(_steps(solver, u), _steps(staged.solver, u), rtol=2e-4, atol=2e-5)


def test_an_unsendable_problem_compiles_at_construction_with_a_warning(fresh_cache, rng):
    prob, u, plan = _problem(rng, (2, 2, 1, 1, 1))

    @br.residual
    def local(d: br.Dof, lo: float) -> float:
        return d.q + d.value - lo

    prob.add(local, d=u.dofs[:1], lo=0.0)
    final, quick = _builds(br.plan(prob, br.order.tree(u)))
    with pytest.warns(RuntimeWarning, match="compiled at construction instead of in another process: residual 'local'"):
        staged = Staged("test", prob, DEVICE, final, "background", lambda cached: (quick, "table-driven"))
    assert (staged.configuration, staged.state, staged.job) == ("tree/serial+specialize", "compiled", None)


def test_ik_solver_solves_at_once_and_switches_to_the_wait_configuration(fresh_cache, monkeypatch, rng):
    """IKSolverBranch (IKOptimizerBranch inside): configuration, pending, wait_compiled, on_switch (called with the
    solver) and report() of a background compile; what takes over is what compile="wait" builds, and both
    configurations' solutions pass the gate against native. The compile model's thresholds are lowered so that
    the UR10's plan-specialised kernel (seconds) counts as slow here."""
    monkeypatch.setattr(compile_bound, "QUICK_COMPILE_S", 1.0)
    monkeypatch.setattr(compile_bound, "TABLE_DRIVEN_COMPILE_S", 0.5)
    model = loaded("ur10").model
    links = ["wrist_3_link", "forearm_link"]
    mask = ik.locked_dof_mask(model, ["wrist_2_joint", "shoulder_pan_joint"])  # held: a plan no other test builds
    from test_ik_adapter import _random_pose, _targets

    q_t = _random_pose(model, rng, 3, spread=0.3)
    q_t[:, ik.dof_coordinates(model)[~mask]] = model.joint_q.numpy()[ik.dof_coordinates(model)[~mask]]  # reachable with them held
    pos, rot = _targets(model, links, q_t)
    objectives = ik.make_objectives(model, links, pos, rot)
    seed = int(rng.integers(1 << 30))
    held = wp.array(mask, dtype=wp.bool, device=model.device)
    kwargs = {"n_seeds": 17, "sampler": "protocol", "rng_seed": seed, "jacobian_mode": "analytic", "joint_dof_mask": held,
              "order": "tree", "schedule": "serial", "specialize": True}
    solver = ik.IKSolverBranch(model, 3, objectives, **kwargs)
    assert solver.configuration["source"] == "quick" and solver.configuration["final"] == "tree/serial+specialize", solver.configuration
    assert solver.pending == "tree/serial+specialize" and solver.report()["compile"]["state"] == "compiling"
    switched = []
    solver.on_switch(switched.append)
    q0 = wp.array(np.tile(model.joint_q.numpy(), (3, 1)), dtype=wp.float32, device=model.device)
    native = ik.solve(model, links, pos, rot, solver="native", rng_seed=seed, joint_dof_mask=held)
    out = wp.zeros_like(q0)
    solver.step(q0, out, iterations=24)
    first = (out.numpy().copy(), ik.best_costs(solver))
    assert solver.wait_compiled(timeout=300), solver.report()["compile"]
    assert switched == [solver] and solver.pending is None
    waited = ik.IKSolverBranch(model, 3, objectives, **kwargs, compile="wait")
    assert solver.configuration == waited.configuration and solver.configuration["configuration"] == "tree/serial+specialize"
    assert (solver.order, solver.schedule_kind, solver.specialize) == ("tree", "serial", True) and solver.solver.specialized
    solver.step(q0, out, iterations=24)
    report = solver.report()["compile"]
    assert report["first"] != report["final"] == "tree/serial+specialize" and report["state"] == "switched", report
    assert report["background_compile_s"] > 0
    for q, costs in (first, (out.numpy(), ik.best_costs(solver))):
        assert_gate_against_native(model, links, pos, rot, q, costs, native.joint_q, native.costs)


# -- the H1 on a fresh kernel cache, in processes of their own ----------------------------------------------


def _run_h1(tmp_path, mode: str, name: str, *options, seed: int = 0) -> dict:
    cache, out = tmp_path / f"cache-{name}", tmp_path / f"{name}.json"
    env = {k: v for k, v in os.environ.items() if k != background.ENV}
    env["WARP_CACHE_PATH"] = str(cache)
    done = subprocess.run([sys.executable, str(SCRIPT), mode, str(out), "--seed", str(seed), *options], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads(out.read_text())


def _native(run: dict):
    """Newton's IKOptimizerLM from the run's start on its targets, 24 iterations: ``(joint_q, costs)``."""
    model = loaded("h1").model
    objectives = ik.make_objectives(model, run["links"], np.asarray(run["positions"], np.float32), np.asarray(run["rotations"], np.float32))
    opt = newton.ik.IKOptimizerLM(model, 4, objectives, jacobian_mode=newton.ik.IKJacobianType.ANALYTIC)
    q = wp.array(np.asarray(run["q0"], np.float32), dtype=wp.float32, device=model.device)
    out = wp.zeros_like(q)
    opt.step(q, out, iterations=24)
    return out.numpy(), opt.costs.numpy()


def _gate_every_step(run: dict, native) -> None:
    model = loaded("h1").model
    pos, rot = np.asarray(run["positions"]), np.asarray(run["rotations"])
    for k, s in enumerate(run["steps"]):
        try:
            assert_gate_against_native(model, run["links"], pos, rot, np.asarray(s["q"]), np.asarray(s["costs"]), *native)
        except AssertionError as exc:
            raise AssertionError(f"{run['mode']} step {k} ({s['configuration']}): {exc}") from None


@pytest.mark.slow
def test_h1_first_step_at_once_then_the_wait_configuration(tmp_path, rng):
    """Fresh kernel caches, the H1 at B = 4: with compile="background" the first step returns at most half as long
    after construction begins as with compile="wait" (both measured here, each mode's best of up to ATTEMPTS runs
    on a loaded machine); then the configuration becomes the one "wait" compiles; every step passes the gate."""
    seed = int(rng.integers(1 << 30))
    waits, quicks = [], []
    for attempt in range(ATTEMPTS):
        waits.append(_run_h1(tmp_path, "wait", f"wait{attempt}", seed=seed))
        quicks.append(_run_h1(tmp_path, "background", f"background{attempt}", seed=seed))
        if min(r["first_step_s"] for r in quicks) <= 0.5 * min(r["first_step_s"] for r in waits):
            break
    times = {"wait": [round(r["first_step_s"], 2) for r in waits], "background": [round(r["first_step_s"], 2) for r in quicks]}
    print(f"seconds from the start of construction to the first step's return: {times}")
    assert min(times["background"]) <= 0.5 * min(times["wait"]), times
    native = _native(waits[0])
    final = waits[0]["steps"][0]["configuration"]
    for wait in waits:
        assert wait["report"]["state"] == "compiled" and wait["steps"][0]["configuration"] == final
        _gate_every_step(wait, native)
    for run in quicks:
        configs = [s["configuration"] for s in run["steps"]]
        assert configs[0] != final and configs[-1] == final and run["report"]["final"] == final, (configs, run["report"])
        assert run["report"]["state"] == "switched" and 0 < run["report"]["background_compile_s"] <= run["steps"][-1]["t"]
        assert not run["warnings"], run["warnings"]
        _gate_every_step(run, native)


@pytest.mark.slow
def test_h1_planted_compile_error_keeps_solving_and_warns(tmp_path, rng):
    """The other process's compile fails (a compiler flag clang refuses, planted there only): every step runs on the
    quick configuration and passes the gate, one RuntimeWarning says why, so does the report."""
    run = _run_h1(tmp_path, "background", "planted", "--plant", seed=int(rng.integers(1 << 30)))
    configs = {s["configuration"] for s in run["steps"]}
    assert configs == {run["report"]["first"]} and run["report"]["first"] != run["report"]["final"], run["report"]
    assert run["report"]["state"] == "failed" and "CPU kernel build failed" in run["report"]["error"], run["report"]
    warned = [w for w in run["warnings"] if w["category"] == "RuntimeWarning" and "background compile" in w["message"]]
    assert len(warned) == 1 and len(run["steps"]) >= 3, run["warnings"]
    _gate_every_step(run, _native(run))



def test_trajectory_solves_at_once_then_switches(fresh_cache, rng):
    """TrajectoryIKBranch: the table-driven levels schedule solves while the chosen fused one compiles in another
    process, then takes over; both land where TrajectoryIKDense lands (a linear problem: one optimum)."""
    import newton
    import newton.ik as nik

    from newton_branch.adapters import trajectory as tj

    builder = newton.ModelBuilder()  # x, y, z prismatic joints carrying one link: a block width no other test has
    links = [builder.add_link(xform=wp.transform_identity(), mass=1.0) for _ in range(3)]
    joints = [builder.add_joint_prismatic(-1 if k == 0 else links[k - 1], links[k], axis=tuple(float(i == k) for i in range(3)),
                                          limit_lower=-10.0, limit_upper=10.0) for k in range(3)]
    builder.add_articulation(joints)
    model = builder.finalize(device=DEVICE)
    P, T = 2, 7
    targets = rng.uniform(-1.0, 1.0, (P * T, 3)).astype(np.float32)
    objectives = [nik.IKObjectivePosition(2, wp.vec3(0.0, 0.0, 0.0), wp.array(targets, dtype=wp.vec3, device=DEVICE)),
                  tj.IKObjectiveJointReference(model, np.zeros(3, np.float32), weight=1e-2),
                  tj.IKObjectiveSmoothness(model, 1, weight=0.05), tj.IKObjectiveSmoothness(model, 2, weight=0.0005)]
    q_in = wp.array(rng.uniform(-1.0, 1.0, (P * T, 3)).astype(np.float32), dtype=wp.float32, device=DEVICE)
    dense = tj.TrajectoryIKDense(model, T, objectives, P)
    want = wp.zeros_like(q_in)
    dense.step(q_in, want, iterations=32)
    opt = tj.TrajectoryIKBranch(model, T, objectives, P, time="cyclic", schedule="fused")
    assert (opt.schedule_kind, opt.time, opt.pending, opt.configuration["source"]) == ("levels", "cyclic", "cyclic/fused", "quick")
    switched = []
    opt.on_switch(switched.append)
    out = wp.zeros_like(q_in)
    opt.step(q_in, out, iterations=32)
    np.testing.assert_allclose(out.numpy(), want.numpy(), atol=1e-4, err_msg="levels, while fused compiles")
    assert opt.wait_compiled(timeout=300) and switched == [opt], opt.report()["compile"]
    assert (opt.schedule_kind, opt.pending, opt.configuration["configuration"]) == ("fused", None, "cyclic/fused")
    assert opt.report()["compile"]["first"] == "cyclic/levels" and opt.report()["compile"]["state"] == "switched"
    opt.step(q_in, out, iterations=32)
    np.testing.assert_allclose(out.numpy(), want.numpy(), atol=1e-4, err_msg="fused, after the switch")


def test_cli_ik_json_records_the_first_and_the_final_configuration(fresh_cache, late_landing, capsys, monkeypatch, rng):
    """``newton-branch ik --json``: first_solve_s, configurations {first, final}, background_compile_s; with
    --compile background a progress line while the fast kernels compile and the chosen configuration timed; with
    --compile wait one configuration throughout. The compile model's thresholds are lowered so that the quadruped's
    plan-specialised kernel (seconds) counts as slow here."""
    from test_scenes import run

    monkeypatch.setattr(compile_bound, "QUICK_COMPILE_S", 1.0)
    monkeypatch.setattr(compile_bound, "TABLE_DRIVEN_COMPILE_S", 0.5)
    args = ["ik", "--batch", 2, "--seed", int(rng.integers(1 << 30)), "--repeats", 1, "--order", "tree", "--schedule", "serial",
            "--specialize", "--lock", "RH_HFE", "--json"]  # the held joint: a plan no other test builds
    rc, out, err = run(capsys, *args, "--compile", "background")
    assert rc == 0, err
    s = json.loads(out)
    assert s["configurations"]["final"] == "tree/serial+specialize" != s["configurations"]["first"], s["configurations"]
    assert 0 < s["first_solve_s"] and 0 < s["background_compile_s"], s
    assert "compiling the fast kernels (tree/serial+specialize) in another process" in err
    from bench.first_solve import from_log  # what bench/first_solve.py reads of a command cut short: the same numbers

    logged = from_log(err)
    assert abs(logged["first_solve_s"] - s["first_solve_s"]) < 0.5 and logged["configurations"] == s["configurations"], (logged, s)
    assert logged["background_compile_s"] == pytest.approx(s["background_compile_s"], abs=0.1)
    assert err.index("compiling the fast kernels") < err.index("compiled in another process in") < err.index("timing:")
    assert (s["plan"], s["schedule"], s["specialize"]) == ("tree", "serial", True)  # what was timed
    rc, out, err = run(capsys, *args, "--compile", "wait")
    assert rc == 0, err
    s = json.loads(out)
    assert s["configurations"] == {"first": "tree/serial+specialize", "final": "tree/serial+specialize"} and s["background_compile_s"] is None
    assert "compiling the fast kernels" not in err
    rc, out, err = run(capsys, "ik", "--solver", "native", "--compile", "wait")
    assert rc == 2 and "--compile applies to --solver branch only" in err


def test_a_captured_graph_keeps_its_kernels_and_on_switch_captures_again(fresh_cache, late_landing, monkeypatch, rng):
    """A graph captured while the quick configuration serves (a step inside a capture never switches) replays the
    quick kernels on their own workspace after the switch; on_switch captures the chosen one, which replays to its
    eager result."""
    monkeypatch.setattr(compile_bound, "QUICK_COMPILE_S", 1.0)
    monkeypatch.setattr(compile_bound, "TABLE_DRIVEN_COMPILE_S", 0.5)
    model = loaded("ur10").model
    mask = ik.locked_dof_mask(model, ["elbow_joint", "wrist_1_joint"])  # held: a plan no other test builds
    from test_ik_adapter import UR10_LINKS, _random_pose, _targets

    pos, rot = _targets(model, UR10_LINKS, _random_pose(model, rng, 2, spread=0.3))
    opt = ik.IKOptimizerBranch(model, 2, ik.make_objectives(model, UR10_LINKS, pos, rot), joint_dof_mask=wp.array(mask, dtype=wp.bool),
                               order="tree", schedule="serial", specialize=True)
    quick = opt.configuration["configuration"]
    assert opt.pending == "tree/serial+specialize" != quick
    q_in = wp.array(_random_pose(model, rng, 2, spread=0.3), dtype=wp.float32, device=model.device)
    out = wp.zeros_like(q_in)

    def solve():
        opt.reset()
        opt.step(q_in, out, iterations=12)

    solve()
    eager_quick = out.numpy().copy()
    with wp.ScopedCapture(device=model.device) as capture:
        solve()
    graphs = {quick: capture.graph}

    def recapture(solver):
        with wp.ScopedCapture(device=model.device) as again:
            solve()
        graphs[solver.configuration["configuration"]] = again.graph

    opt.on_switch(recapture)
    assert opt.configuration["configuration"] == quick  # the step inside the capture did not switch
    assert opt.wait_compiled(timeout=300) and set(graphs) == {quick, "tree/serial+specialize"}
    out.zero_()
    wp.capture_launch(graphs[quick])
    np.testing.assert_array_equal(out.numpy(), eager_quick)  # the quick kernels on their own workspace
    solve()
    eager_final = out.numpy().copy()
    out.zero_()
    wp.capture_launch(graphs["tree/serial+specialize"])
    np.testing.assert_array_equal(out.numpy(), eager_final)
    np.testing.assert_allclose(eager_final, eager_quick, atol=2e-3)  # the same LM solve, float32 rounding apart


def test_cli_traj_solves_first_on_levels_and_times_the_chosen_schedule(fresh_cache, late_landing, capsys, rng):
    """``newton-branch traj --compile background``: the progress line while the fused kernels compile, then the
    fused schedule timed; --compile with the native solver is an input error."""
    from test_scenes import run

    args = ["traj", "fr3", "--frames", 5, "--problems", 3, "--seed", int(rng.integers(1 << 30)), "--time", "chrono", "--schedule", "fused",
            "--json"]  # 3 problems of 5 frames on the FR3: a plan no other test builds
    rc, out, err = run(capsys, *args, "--compile", "background")
    assert rc == 0, err
    s = json.loads(out)
    assert "compiling the fast kernels (chrono/fused) in another process; solving meanwhile runs chrono/levels" in err
    assert err.index("compiled in another process in") < err.index("timing")
    assert (s["time"], s["schedule"], s["configuration"]["configuration"]) == ("chrono", "fused", "chrono/fused")
    rc, out, err = run(capsys, "traj", "fr3", "--frames", 5, "--solver", "native", "--compile", "wait")
    assert rc == 2 and "--compile applies to --solver branch only" in err
