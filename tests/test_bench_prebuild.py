"""bench/prebuild.py: launches are recorded without running, and a recorded module compiles for a
CUDA architecture with NVRTC on a machine without a GPU, packed as a kernel cache."""

from __future__ import annotations

import tarfile

import numpy as np
import warp as wp

from bench import prebuild as pre


@wp.kernel
def _add_one(a: wp.array(dtype=wp.float32)):
    i = wp.tid()
    a[i] = a[i] + 1.0


@wp.kernel
def _tile_sum(a: wp.array(dtype=wp.float32), out: wp.array(dtype=wp.float32)):
    t = wp.tile_load(a, shape=8)
    wp.tile_store(out, wp.tile_sum(t))


def test_launches_are_recorded_not_run():
    a = wp.zeros(4, dtype=wp.float32, device="cpu")
    out = wp.zeros(1, dtype=wp.float32, device="cpu")
    found = {}
    with pre.recorded_launches(found):
        wp.launch(_add_one, dim=4, inputs=[a], device="cpu")
        wp.launch_tiled(_tile_sum, dim=1, inputs=[a, out], block_dim=32, device="cpu")
    assert np.all(a.numpy() == 0.0), "a recorded launch must not run"
    module = _add_one.module
    assert (id(module), 256) in found and (id(module), 32) in found  # the CUDA block sizes, not the CPU's 1
    wp.launch(_add_one, dim=4, inputs=[a], device="cpu")  # launches run again afterwards
    assert np.all(a.numpy() == 1.0)


def test_compile_for_sm90_and_pack(tmp_path):
    found = {(id(_add_one.module), 256): _add_one.module}
    cache = tmp_path / "cache"
    cache.mkdir()
    saved = wp.config.kernel_cache_dir
    try:
        records = pre.compile_all(found, 90, str(cache))
    finally:
        wp.config.kernel_cache_dir = saved
    assert records and records[0]["compiled"]
    assert not pre.compile_all(found, 90, str(cache))[0]["compiled"]  # the second time: found in the cache
    wp.config.kernel_cache_dir = saved
    size = pre.pack(str(cache), tmp_path / "kc.tgz", [records[0]["dir"]])
    assert size > 0
    with tarfile.open(tmp_path / "kc.tgz") as tar:
        names = tar.getnames()
    assert any(n.endswith(".sm90.cubin") for n in names), names
    assert not any(n.startswith("lto") for n in names)


def test_a_solver_is_recorded_at_the_block_sizes_cuda_loads(rng):
    """``record_solver``: every module of a compiled solver at its CUDA block size (the table-driven LANES
    module at its schedule's ``k x width``, replacing a launch recorder's guess; the others at their own)."""
    from test_solver import build_problem

    import newton_branch as br
    from newton_branch.codegen import lanes, thread

    robot = br.Articulation(parent=(-1, 0, 0, 1), dof_width=(1, 1, 2, 1))
    prob, u, _, _ = build_problem(robot, 2, None, rng, [2, 3])
    plan = br.plan(prob, br.order.tree(u))
    schedule = br.Schedule.instance_blocks(plan, k=4)
    solver = br.compile(plan, schedule, device="cpu")
    module = lanes.lanes_kernel.module
    found = {(id(module), 256): module}  # what a CPU launch recording guesses
    pre.record_solver(found, solver)
    assert (id(module), schedule.block_dim) in found and (id(module), 256) not in found
    assert schedule.block_dim == 4 * schedule.lanes_per_instance
    levels = br.compile(plan, br.Schedule.levels(plan), device="cpu")
    pre.record_solver(found, levels)
    assert (id(thread.up_kernel.module), 128) in found  # the THREAD front module's own block size
    assert all(k.module in found.values() for k in levels.kernels())


def test_timings_count_what_a_configuration_adds_to_native(tmp_path):
    """``--timings``: per (robot, configuration) the cold seconds of the modules it launches beyond native's."""
    import json
    from types import SimpleNamespace

    shared, own = SimpleNamespace(name="fk"), SimpleNamespace(name="nb_serial_x")
    found = {(1, 256): shared, (2, 128): own}
    records = [{"module": "fk", "block_dim": 256, "seconds": 5.0, "compiled": True},
               {"module": "nb_serial_x", "block_dim": 128, "seconds": 42.0, "compiled": True}]
    owners = {("g1", "native"): {(1, 256)}, ("g1", "tree/serial+specialize"): {(1, 256), (2, 128)},
              ("g1", "tree/levels"): {(1, 256)}}
    path = tmp_path / "t.json"
    pre.write_timings(path, owners, found, records, SimpleNamespace(arch=90))
    out = json.loads(path.read_text())
    rows = {r["config"]: r for r in out["rows"]}
    assert rows["tree/serial+specialize"]["cold_compile_s"] == 42.0 and [m["module"] for m in rows["tree/serial+specialize"]["modules"]] == ["nb_serial_x"]
    assert rows["tree/levels"]["cold_compile_s"] == 0.0 and out["native_s"] == {"g1": 5.0}
    assert out["rows"][0]["config"] == "tree/serial+specialize", "the largest first"
