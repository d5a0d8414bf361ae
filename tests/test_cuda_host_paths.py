"""The host side of every CUDA branch, run on a machine without a GPU against a fake CUDA device.

CI has no GPU, so host code that runs only where ``device.is_cuda`` holds (the tuning cache's device
identity, the configuration rules and compile-time pruning for ``cuda:0``, schedule reports with CUDA
block sizes, the tile budget, module-cache checks at a module's own block size) is exercised here with
``wp.get_device("cuda:0")`` answering a ``FakeCudaDevice``: an error of the kind that once crashed
``auto`` on every GPU (a Warp name that does not exist) fails this file instead. A second test reads
every ``wp.<name>`` the project's code uses and requires it to exist in Warp.
"""

from __future__ import annotations

import ast
import functools
import os
from pathlib import Path

import pytest
import warp as wp
from conftest import ROOT, frames_problem

import newton_branch as br
from newton_branch.plan import symbolic
from newton_branch.runtime import modules, storage
from newton_branch.runtime.drivers.block import tile_budget
from newton_branch.tuning import cache as tuning
from newton_branch.tuning import configs
from newton_branch.tuning.choose import Asked, Request, choose

H100_SHARED_BYTES = 232448  # opt-in shared memory per block of an sm_90 GPU
pytestmark = pytest.mark.skipif(os.environ.get("NEWTON_BRANCH_TEST_DEVICE", "cpu") != "cpu",
                                reason="a fake CUDA device for machines without one (a GPU run has the real one)")


class FakeCudaDevice:
    """What host code reads of a Warp CUDA device (``warp.context.Device``), with an H100's numbers."""

    is_cuda, is_cpu, is_uva = True, False, True
    alias, ordinal, arch, sm_count = "cuda:0", 0, 90, 132
    name = "NVIDIA H100 80GB HBM3 (fake)"
    max_shared_memory_per_block = H100_SHARED_BYTES
    total_memory = free_memory = 80 * 2**30
    context = None

    def __str__(self) -> str:
        return self.alias

    __repr__ = __str__


@pytest.fixture
def cuda(monkeypatch) -> FakeCudaDevice:
    """``wp.get_device("cuda[:0]")`` (or of the fake itself) answers the fake; a CUDA 13.0 driver; the CPU as it is."""
    fake, real = FakeCudaDevice(), wp.get_device

    def get_device(ident=None):
        if ident is fake or (isinstance(ident, str) and ident in ("cuda", "cuda:0")):
            return fake
        return real(ident)

    monkeypatch.setattr(wp, "get_device", get_device)
    monkeypatch.setattr(wp, "get_cuda_driver_version", lambda: (13, 0))
    monkeypatch.setattr(wp, "is_cuda_available", lambda: True)
    return fake


@functools.cache
def cpu_robot(name: str):
    """A shipped robot loaded on the CPU (whatever the test device: the CUDA device here is the fake)."""
    from newton_branch.apps.robots import load_robot

    return load_robot(name, device="cpu")


def robot(name: str):
    return cpu_robot(name).articulation


def ik_plans(name: str, rows: int):
    """The single-frame IK problem of a shipped robot (``apps.problems.ik_problem``) and ``order -> plan``."""
    from newton_branch.apps.problems import ik_problem

    ik = ik_problem(robot(name), instances=rows)
    plans = {}

    def plan_of(order: str):
        if order not in plans:
            plans[order] = br.plan(ik.problem, getattr(br.order, order)(ik.u))
        return plans[order]

    return ik, plan_of


def test_device_identity_and_cache_key_name_the_gpu_and_driver(cuda, tmp_path):
    ident = tuning.device_identity("cuda:0")
    assert ident == {"device_name": cuda.name, "driver": "CUDA driver 13.0"}
    key = tuning.cell_key("s", 68, None, "cuda:0")
    assert (key["device_name"], key["driver"], key["rows"]) == (cuda.name, "CUDA driver 13.0", 68)
    assert tuning.cell_key("s", 68, None, "cpu")["device_name"] == "cpu"
    # an entry tuned on this GPU applies here, one tuned on the CPU does not
    tc = tuning.TuningCache(tmp_path / "t.json")
    tc.record({"key": key, "winner": "tree/levels", "winner_ms": 1.0, "candidates": []})
    tc.record({"key": tuning.cell_key("s", 68, None, "cpu"), "winner": "dense/serial", "candidates": []})
    config, info = choose(Request("s", 68, 6, "cuda:0", Asked(cache=tc)))
    assert (config.name, info["source"]) == ("tree/levels", "tuned"), info
    assert tc.lookup(tuning.cell_key("s", 68, None, "cpu"))["winner"] == "dense/serial"


def test_untuned_auto_on_cuda_picks_a_cuda_candidate(cuda, tmp_path):
    config, info = choose(Request("untuned", 16 * 17, 35, "cuda:0", Asked(cache=tmp_path / "none.json")))
    assert info["source"] in ("cost model", "rule"), info
    assert config in configs.candidates(cuda=True)
    if info["source"] == "cost model":
        assert "on CUDA" in info["why"], info


@pytest.mark.parametrize("name", ["ur10", "h1"])
def test_ik_auto_on_cuda_picks_by_runtime_within_the_native_compile_bound(cuda, name, tmp_path):
    """``IKOptimizerBranch``'s ``"auto"`` for ``cuda:0`` untuned: the cost model's fastest CUDA candidate among
    those ``slow_to_compile`` keeps; compile time is only a bound relative to native's first call, so the
    plan-specialised serial kernel stays in on the H1 too (the dense plan's register front does not)."""
    from newton_branch.adapters import ik as ik_adapter
    from newton_branch.tuning import compile_bound, costmodel

    ik, plan_of = ik_plans(name, 17)
    n = robot(name).n_dofs
    config, info = ik_adapter.choose_configuration(ik.problem, 17, "cuda:0", Asked(cache=tmp_path / "none.json", plan_of=plan_of))
    assert config in configs.candidates(cuda=True)
    assert ik_adapter.slow_to_compile(config, n, True, plan_of) is None, info
    assert info["rows"] == 17 and info["structure"] == symbolic.of(ik.problem).structure_hash(instances=False)
    assert ik_adapter.default_configuration(n, 17, "cuda:0") == ("tree", "serial", True)
    slow = [c.name for c in configs.candidates(cuda=True) if ik_adapter.slow_to_compile(c, n, True, plan_of)]
    assert "tree/serial+specialize" not in slow and "tree/instance_blocks+specialize" not in slow, slow
    seconds = compile_bound.predicted_cold_compile_seconds(configs.parse("tree/serial+specialize"), plan_of)
    assert 0 < seconds <= compile_bound.native_cold_compile_seconds(n)
    if name == "h1":
        assert "dense/serial+specialize" in slow
    kept = [c for c in configs.candidates(cuda=True) if c.name not in slow]
    ranked = [(c, ms) for c, ms in costmodel.shipped().rank(kept, 17, n, cuda=True) if ms is not None]
    assert info["source"] == "cost model" and config == ranked[0][0], info


def test_compile_bound_is_natives_first_call(cuda, monkeypatch):
    """A plan-specialised module predicted to compile cold for longer than native's first call is left out,
    with a message naming both predictions; the same module is kept when native's is longer."""
    from newton_branch.tuning import compile_bound

    _, plan_of = ik_plans("ur10", 17)
    n = robot("ur10").n_dofs
    c = configs.parse("tree/serial+specialize")
    seconds = compile_bound.predicted_cold_compile_seconds(c, plan_of)
    assert compile_bound.slow_to_compile(c, n, True, plan_of) is None
    monkeypatch.setattr(compile_bound, "NATIVE_COLD_COMPILE_S", (seconds - 1.0, 0.0))
    why = compile_bound.slow_to_compile(c, n, True, plan_of)
    assert why and f"about {seconds:.0f} s of cold NVRTC compile" in why and f"over the {seconds - 1.0:.0f} s native" in why
    assert compile_bound.slow_to_compile(c, n, False, plan_of) is None  # the CPU is not judged by the GPU machine's model
    assert compile_bound.predicted_cold_compile_seconds(configs.parse("tree/levels"), plan_of) is None
    assert compile_bound.slow_to_compile(configs.parse("tree/levels"), n, True, plan_of) is None


def test_trajectory_auto_and_search_space_on_cuda(cuda, tmp_path):
    from newton_branch.adapters import trajectory as tj

    config, info = tj.choose_configuration(frames_problem(1), 1, "cuda:0", Asked(cache=tmp_path / "none.json", frames=128))
    assert (config.solver_options(), info["source"]) == ({"time": "cyclic", "schedule": "fused"}, "rule")
    space = tj.candidates(cuda=True)
    assert len(space) == 8 and all("@" in c for c in space) and "cyclic/fused@64" in space
    assert all("@" not in c for c in tj.candidates(cuda=False))


def test_tuner_prunes_on_cuda(cuda):
    from newton_branch.apps import tune

    ik, plan_of = ik_plans("h1", 17)
    n = robot("h1").n_dofs
    assert tune._pruned(configs.parse("tree/serial+specialize"), 17, n, plan_of, cuda.free_memory, cuda=True) is None
    why = tune._pruned(configs.parse("dense/serial+specialize"), 17, n, plan_of, cuda.free_memory, cuda=True)
    assert why and "register front" in why
    assert tune._pruned(configs.parse("tree/levels"), 17, n, plan_of, cuda.free_memory, cuda=True) is None
    assert "exceeds the device's free" in tune._pruned(configs.parse("tree/levels"), 17, n, plan_of, 1, cuda=True)


def test_schedule_reports_and_tile_budget_with_cuda_block_sizes(cuda):
    """Threads per block, threads per instance and shared memory as a CUDA launch runs them."""
    plan = ik_plans("g1", 4)[1]("tree")
    widest = max(len(level) for level in plan.levels)
    budget = tile_budget(cuda, None)
    assert budget == H100_SHARED_BYTES
    with pytest.raises(ValueError, match=r"shared_memory_budget=232449 B is more than cuda:0 allows per block \(232448 B\)"):
        tile_budget(cuda, H100_SHARED_BYTES + 1)
    lanes = br.Schedule.instance_blocks(plan, k=2)
    r = lanes.report(cpu=False)
    assert (r["block_dim"], r["instances_per_block"], r["threads_per_instance"]) == (2 * widest, 2, widest)
    assert lanes.report(cpu=True)["block_dim"] == 1
    for kind in ("cooperative", "fused"):
        for block_dim in (64, 128):
            sched = getattr(br.Schedule, kind)(plan, block_dim=block_dim)
            r = sched.report(cpu=False, shared_memory_budget=budget)
            assert r["block_dim"] == block_dim == sched.threads
            assert r["threads_per_instance"] == sched.lanes_per_instance * block_dim
            assert 0 < r["shared_memory_bytes_per_block"] <= budget and r["split_classes"] == []
            assert sched.report(cpu=True)["threads_per_instance"] == sched.lanes_per_instance


def test_solver_kernels_and_block_sizes_for_cuda(rng):
    """A solver compiled on the CPU names the modules CUDA would load (instance blocks: the barrier driver
    instead of the CPU's sequential one), at the block size CUDA launches them (``k`` x the widest level)."""
    from test_solver import build_problem

    prob, u, _, _ = build_problem(br.Articulation(parent=(-1, 0, 0, 1), dof_width=(1, 2, 1, 1)), 2, None, rng, [2, 3])
    plan = br.plan(prob, br.order.tree(u))
    solver = br.compile(plan, br.Schedule.instance_blocks(plan, k=2), device="cpu")
    on_cuda, on_cpu = ({k.key for k in solver.kernels(cuda=c)} for c in (True, False))
    assert on_cuda != on_cpu and on_cpu == {k.key for k in solver.kernels()}
    module = solver.kernels(cuda=True)[0].module
    assert solver.driver.block_dim_of(module, cuda=True) == solver.schedule.block_dim == 2 * max(len(level) for level in plan.levels)
    assert solver.driver.block_dim_of(module, cuda=False) == 1


def test_module_cache_check_resolves_the_modules_own_block_size(tmp_path, monkeypatch):
    """``Module.load(device, block_dim=None)`` loads at the module's own ``block_dim`` option (how CUDA
    launches run): a module already loaded in this process counts as cached even where Warp's kernel
    cache directory lacks it (another directory, as in a test), or every warm CUDA load reports cold."""

    @wp.kernel(module="unique")
    def _scale(a: wp.array(dtype=wp.float32)):
        a[wp.tid()] = 2.0 * a[wp.tid()]

    cpu = wp.get_device("cpu")
    module = _scale.module
    module.load(cpu, block_dim=None)
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))  # an empty cache: only the loaded exec can answer
    assert modules.is_cached(module, cpu, None)
    assert modules.is_cached(module, cpu, module.options["block_dim"])
    assert not modules.is_cached(module, cpu, 7)  # a block size never loaded nor cached


def test_free_memory_and_default_device_on_cuda(cuda):
    from newton_branch.apps import scenes

    assert storage.free_memory(cuda) == cuda.free_memory
    assert scenes.default_device() == "cuda:0"


# -- every Warp name the project uses exists --------------------------------------------------------

SOURCES = ("newton_branch", "adapters", "scenes", "bench", "examples", "tests")
KERNEL_SYNTAX = ("adjoint",)  # read by Warp's code generator in @wp.func_grad bodies (wp.adjoint[x]), no attribute


def warp_names(path: Path):
    """``(chain, line)`` of every outermost attribute chain ``wp.a.b...`` / ``warp.a.b...`` of a source file."""
    tree = ast.parse(path.read_text(), str(path))
    inner = {id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Attribute)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and id(node) not in inner:
            chain, value = [], node
            while isinstance(value, ast.Attribute):
                chain.append(value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in ("wp", "warp"):
                yield tuple(reversed(chain)), node.lineno


def missing_warp_name(chain: tuple) -> str | None:
    """The first name of ``chain`` that Warp lacks (walking modules only: ``wp.config.log_level``,
    ``wp.types.type_size``), or ``None``. Kernel builtins (``wp.tid``, ``wp.tile_load``) count as present."""
    import types

    from warp._src.context import builtin_functions  # the kernel builtins' registry (pinned Warp 1.19)

    obj = wp
    for i, name in enumerate(chain):
        if i == 0 and (name in builtin_functions or name in KERNEL_SYNTAX):
            return None
        if not hasattr(obj, name):
            return ".".join(("wp", *chain[: i + 1]))
        obj = getattr(obj, name)
        if not isinstance(obj, types.ModuleType):
            return None
    return None


def test_every_warp_name_in_the_code_exists():
    """``wp.context.runtime`` crashed ``auto`` on every GPU: Warp 1.19 has no ``wp.context``. Every
    ``wp.<name>`` chain of the project's sources must resolve in the pinned Warp."""
    missing = [f"{path.relative_to(ROOT)}:{line}: {name}" for root in SOURCES for path in sorted((ROOT / root).rglob("*.py"))
               for chain, line in warp_names(path) if (name := missing_warp_name(chain))]
    assert not missing, "Warp 1.19 has no such name:\n" + "\n".join(missing)


def test_the_name_check_catches_a_missing_name(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("import warp as wp\nv = wp.context.runtime.driver_version\nok = wp.get_cuda_driver_version()\nt = wp.tid\nwp.config.quiet = True\n")
    found = [missing_warp_name(chain) for chain, _ in warp_names(bad)]
    assert [f for f in found if f] == ["wp.context", "wp.config.quiet"], found
    assert missing_warp_name(("config", "log_level")) is None and missing_warp_name(("types", "type_size")) is None
    assert missing_warp_name(("config", "no_such_option")) == "wp.config.no_such_option"


def test_targets_on_another_device_than_the_model_are_refused():
    """With Warp's default launch check (none), a target array on another device than the model would
    hand a kernel a pointer it cannot read (an illegal memory access on CUDA): refused up front."""
    import types

    import newton.ik as ik

    from newton_branch.newton_ik.objectives import validate_objectives

    model = cpu_robot("ur10").model
    obj = ik.IKObjectivePosition(1, wp.vec3(0.0), wp.zeros(2, dtype=wp.vec3, device=model.device))
    validate_objectives(model, [obj])
    obj.target_positions = types.SimpleNamespace(device="cuda:7")
    with pytest.raises(ValueError, match=rf"its targets are on cuda:7, the model on {model.device}; create them on the model's device"):
        validate_objectives(model, [obj])
