"""newton_branch.registry: built-in IK solvers, run-time registration, the entry-point group."""

from __future__ import annotations

import importlib.metadata
import inspect
import subprocess
import sys
import types

import numpy as np
import pytest

import newton_branch as br
from newton_branch import registry


@pytest.fixture(autouse=True)
def fresh_registry():
    registry._reset_for_tests()
    yield
    registry._reset_for_tests()


def _fake_entry_points(monkeypatch, *entries):
    """Make ``importlib.metadata.entry_points(group=...)`` return the installed ones (the built-ins of
    this package's pyproject.toml) followed by ``entries`` for our group."""
    real = importlib.metadata.entry_points
    eps = list(real(group=registry.ENTRY_POINT_GROUP))
    eps += [importlib.metadata.EntryPoint(name=n, value=v, group=registry.ENTRY_POINT_GROUP) for n, v in entries]

    def fake(**kw):
        if kw.get("group") == registry.ENTRY_POINT_GROUP:
            return eps
        return real(**kw)

    monkeypatch.setattr(importlib.metadata, "entry_points", fake)


def test_builtin_ik_solvers_share_one_signature():
    """Both built-ins are newton.ik.IKSolver classes taking IKSolver's exact signature (branch adds its own
    keywords after it): one call for either."""
    import newton.ik

    assert {"branch", "native"} <= set(registry.available("ik"))
    branch, native = registry.get("ik", "branch"), registry.get("ik", "native")
    def params(cls):  # names, kinds, defaults (not annotations)
        return [(p.name, p.kind, p.default) for p in inspect.signature(cls).parameters.values()]

    newton_params = params(newton.ik.IKSolver)
    for cls in (branch, native):
        assert issubclass(cls, newton.ik.IKSolver)
        assert params(cls)[: len(newton_params)] == newton_params, cls
    assert params(native) == newton_params
    from newton_branch.adapters import ik

    assert branch is ik.IKSolverBranch and native is ik.IKSolverNative


def test_builtin_trajectory_solvers_share_one_signature():
    """``trajectory:native`` is TrajectoryIKDense, ``trajectory:branch`` TrajectoryIKBranch, which takes the
    native signature and adds its own keywords after it; both are newton.ik.IKOptimizerLM subclasses."""
    import newton.ik

    from newton_branch.adapters import trajectory

    branch, native = registry.get("trajectory", "branch"), registry.get("trajectory", "native")
    assert branch is trajectory.TrajectoryIKBranch and native is trajectory.TrajectoryIKDense
    assert issubclass(native, newton.ik.IKOptimizerLM) and issubclass(branch, native)
    def params(cls):  # the constructor's parameters after self: names, kinds, defaults
        return [(p.name, p.kind, p.default) for p in list(inspect.signature(cls.__init__).parameters.values())[1:]]

    assert params(branch)[: len(params(native))] == params(native)
    assert [n for n, *_ in params(native)][:4] == ["model", "n_frames", "objectives", "n_problems"]


def test_unknown_name_lists_available(rng):
    name = f"nope_{int(rng.integers(1 << 32)):08x}"
    with pytest.raises(ValueError, match=rf"unknown ik solver '{name}'; available: .*branch.*native"):
        registry.get("ik", name)
    with pytest.raises(ValueError, match="no solvers of kind 'wrench'; known kinds: contact, ik, trajectory"):
        registry.get("wrench", "steel")


def test_register_and_replace(rng):
    calls = []

    def factory(model, n_problems, objectives, **kw):
        calls.append((model, n_problems))
        return "made"

    name = f"mine_{int(rng.integers(1 << 32)):08x}"
    registry.register("ik", name, factory)
    assert name in registry.available("ik")
    assert registry.get("ik", name)(None, 3, []) == "made" and calls == [(None, 3)]
    with pytest.raises(ValueError, match=f"ik:{name} is registered already"):
        registry.register("ik", name, factory)
    registry.register("ik", name, lambda *a, **k: "other", replace=True)
    assert registry.get("ik", name)(None, 1, []) == "other"
    with pytest.raises(TypeError, match="factory must be callable"):
        registry.register("ik", "x", 42)
    with pytest.raises(TypeError, match="without ':'"):
        registry.register("ik", "a:b", factory)


def test_entry_points_load_lazily(monkeypatch, rng):
    module = f"fake_solvers_{int(rng.integers(1 << 32)):08x}"
    _fake_entry_points(monkeypatch, ("ik:plugged", f"{module}:make"), ("trajectory:plugged", f"{module}:make_traj"))
    # listed without importing the plug-in (its module does not even exist yet)
    assert "plugged" in registry.available("ik") and "plugged" in registry.available("trajectory")
    assert module not in sys.modules
    fake = types.ModuleType(module)
    fake.make = lambda model, n_problems, objectives, **kw: ("plugged", n_problems)
    fake.make_traj = lambda *a, **k: "traj"
    monkeypatch.setitem(sys.modules, module, fake)
    assert registry.get("ik", "plugged")(None, 5, []) == ("plugged", 5)
    assert registry.get("trajectory", "plugged")() == "traj"


def test_bad_entry_points(monkeypatch, rng):
    missing = f"missing_{int(rng.integers(1 << 32)):08x}"
    _fake_entry_points(monkeypatch, ("no_colon", "x:y"), ("ik:broken", f"{missing}:f"),
                       ("ik:branch", "somewhere.else:factory"))
    with pytest.warns(UserWarning) as record:
        names = registry.available("ik")
    messages = " ".join(str(w.message) for w in record)
    assert "'no_colon'" in messages and "not named 'kind:name'" in messages
    assert "'ik:branch'" in messages and "clashes" in messages
    assert "broken" in names
    with pytest.raises(ImportError, match=f"solver ik:broken could not be loaded from {missing}:f"):
        registry.get("ik", "broken")
    from newton_branch.adapters import ik

    assert registry.get("ik", "branch") is ik.IKSolverBranch  # the built-in was kept


def test_core_imports_no_adapter():
    code = ("import sys, newton_branch, newton_branch.registry as r; print(sorted(r.available('ik'))); "
            "print(any(m.startswith('newton_branch.adapters') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split("\n")
    assert "'branch'" in out[0] and "'native'" in out[0]
    assert out[1] == "False"


def test_factories_called_identically(rng):
    """A scene runner's call: the same arguments (IKSolver's vocabulary) through either name give comparable solvers."""
    import warp as wp
    from conftest import loaded

    from newton_branch.adapters import ik

    model = loaded("ur10").model
    q_t = np.tile(model.joint_q.numpy(), (2, 1)).astype(np.float32) + rng.uniform(-0.5, 0.5, (2, 6)).astype(np.float32)
    body = br.Articulation.from_newton(model).body_index("wrist_3_link")
    pose = ik.forward_kinematics(model, q_t)[:, [body]]
    q0 = wp.array(np.tile(model.joint_q.numpy(), (2, 1)), dtype=wp.float32, device=model.device)
    results = {}
    for name in ("branch", "native"):
        objectives = ik.make_objectives(model, ["wrist_3_link"], pose[..., :3], pose[..., 3:])
        solver = registry.get("ik", name)(model, 2, objectives, sampler="protocol", n_seeds=3, rng_seed=7,
                                          jacobian_mode="analytic")
        out = wp.zeros_like(q0)
        solver.step(q0, out, iterations=24)
        results[name] = out.numpy()
        with pytest.raises(TypeError, match="unexpected keyword argument 'bogus'"):
            registry.get("ik", name)(model, 2, objectives, bogus=1)
    for q in results.values():
        got = ik.forward_kinematics(model, q)[:, body, :3]
        assert np.abs(got - pose[:, 0, :3]).max() < 1e-3
