"""Measured configuration choice: configuration names, the cost model, the tuning cache, ``auto``, and
``newton-branch tune``.

The issue's CPU demonstration runs as a slow test: ``newton-branch tune ur10 --batch 2 4 --device cpu
--budget 120`` completes and writes the cache; ``newton-branch ik ur10 --batch 4 --device cpu`` then says it
used the cached winner, and that configuration passes the matched-accuracy gate against native. A corrupt
or foreign cache file is ignored with a ``TuningCacheWarning``, never trusted.
"""

from __future__ import annotations

import json
import math
import re
import warnings

import numpy as np
import pytest
from conftest import frames_problem, loaded

import newton_branch as br
from newton_branch.apps import cli, scenes
from newton_branch.apps.problems import ik_problem
from newton_branch.apps.scene_common import resolve_robot
from newton_branch.apps.scene_files import Scene
from newton_branch.apps.scene_gate import gate
from newton_branch.plan import symbolic
from newton_branch.tuning import cache as tuning
from newton_branch.tuning import configs, costmodel
from newton_branch.tuning.choose import Asked, Request, choose

STRUCTURE = "0" * 64


# -- configuration names -----------------------------------------------------------------------------


@pytest.mark.parametrize("cuda", [False, True])
def test_every_candidate_name_parses_back_to_itself(cuda):
    space = configs.candidates(cuda=cuda)
    assert len({c.name for c in space}) == len(space)
    for c in space:
        assert configs.parse(c.name) == c
        opts = c.solver_options()
        assert (opts["order"], opts["schedule"], opts["specialize"]) == (c.order, c.schedule, c.specialize)
    tile = [c for c in space if c.schedule in ("cooperative", "fused")]
    assert {c.block_dim for c in tile} == ({64, 128} if cuda else {None})


@pytest.mark.parametrize("name, fragment", [("tree", "spell it"), ("tree/levels+specialize", "+specialize needs"),
                                            ("tree/serial@64", "tile schedules"), ("sparse/serial", "order 'sparse'"),
                                            ("tree/fused@x", "not a block size"), ("tree/serial+fast", "spell it")])
def test_bad_configuration_names_say_what_is_wrong(name, fragment):
    with pytest.raises(ValueError, match=re.escape(fragment)):
        configs.parse(name)


# -- the cost model ----------------------------------------------------------------------------------


def test_a_fit_recovers_an_exact_law(rng):
    c = rng.uniform(-0.5, 0.5, costmodel.N_COEFFICIENTS)
    samples = []
    for rows in (17, 68, 272, 1088, 4352):
        for dofs in (6, 9, 16, 29, 51):
            r, d = costmodel.features(rows, dofs)
            samples.append((rows, dofs, math.exp(float(np.dot(c, costmodel.basis(r, d))))))
    f = costmodel.fit(samples, ridge=0.0)
    assert np.allclose(f.coefficients, c, atol=1e-8), (f.coefficients, c)
    assert f.rms_log < 1e-8
    rows, dofs, ms = samples[7]
    assert f.predict_ms(rows, dofs) == pytest.approx(ms, rel=1e-8)
    # outside the fitted range the features are clamped: no extrapolated curve
    assert f.predict_ms(10**7, 51) == pytest.approx(f.predict_ms(4352, 51), rel=1e-12)


def test_the_cpu_form_recovers_its_law_and_extrapolates_rows_not_dofs(rng):
    """``OVERHEAD_ROWS`` (the CPU's: launches plus a time per row): a fit recovers an exact law, predicts more
    rows along it (a solve on Warp's CPU backend costs its rows one after another; the log-quadratic form
    clamps and predicted 132 ms for a 9.8 s G1 solve at B = 1024), and has no prediction for dofs outside
    its range."""
    c = (math.log(rng.uniform(5.0, 15.0)), rng.uniform(-0.2, 0.2), math.log(rng.uniform(0.001, 0.01)), rng.uniform(0.5, 1.5),
         rng.uniform(0.0, 0.05))

    def law(rows, dofs):
        r, d = costmodel.features(rows, dofs)
        return math.exp(c[0] + c[1] * d) + rows * math.exp(c[2] + c[3] * d + c[4] * r)

    samples = [(rows, dofs, law(rows, dofs)) for rows in (17, 68, 272, 1088, 4352) for dofs in (6, 9, 16, 35)]
    f = costmodel.fit(samples, ridge=0.0, form=costmodel.OVERHEAD_ROWS)
    assert f.form == costmodel.OVERHEAD_ROWS and f.rms_log < 1e-6, (f.coefficients, c)
    assert f.predict_ms(17408, 12) == pytest.approx(law(17408, 12), rel=1e-4)  # 4x the fitted rows, dofs within range
    assert f.predict_ms(68, 51) is None and f.predict_ms(68, 3) is None  # outside 6 .. 35 dofs (and the margin)
    assert f.predict_ms(68, 40) == pytest.approx(f.predict_ms(68, 35))  # within the margin: clamped
    round_trip = costmodel.CostModel.from_dict(costmodel.CostModel({"cpu": {"tree/serial": f}}).as_dict())
    assert round_trip.predict_ms("tree/serial", 17408, 12, cuda=False) == pytest.approx(law(17408, 12), rel=1e-4)
    slower = [(rows, dofs, 20.0 * 0.5 ** math.log2(rows)) for rows, dofs, _ in samples]  # a time per row that falls
    assert costmodel.fit(slower, form=costmodel.OVERHEAD_ROWS).coefficients[4] == 0.0


def test_the_shipped_model_is_the_fit_of_the_committed_maps(tmp_path):
    from bench import fit_cost_model as fit_script

    out = tmp_path / "cost_model.json"
    assert fit_script.main(["--out", str(out)]) == 0
    fresh, shipped = json.loads(out.read_text()), json.loads(costmodel.MODEL_FILE.read_text())
    assert fresh["sources"] == shipped["sources"]
    assert fresh["fits"].keys() == shipped["fits"].keys()
    for dc in fresh["fits"]:
        assert fresh["fits"][dc].keys() == shipped["fits"][dc].keys(), dc
        for name, f in fresh["fits"][dc].items():
            assert np.allclose(f["coefficients"], shipped["fits"][dc][name]["coefficients"], rtol=1e-9, atol=1e-12), (dc, name)
    model = costmodel.shipped()
    assert model.predict_ms("tree/serial+specialize", 68, 6, cuda=True) > 0
    assert model.predict_ms("tree/serial+specialize", 68, 6, cuda=False) > 0


def test_check_compares_predictions_with_a_map(tmp_path):
    """``bench/fit_cost_model.py --check``: predicted / measured per configuration and overall (median, and
    the ratio farthest from 1 either way) over the rows a fit would use (gate-passing and native rows)."""
    from bench import fit_cost_model as fit_script

    model = costmodel.CostModel({"cuda": {"native": costmodel.Fit((math.log(2.0), 0, 0, 0, 0), (0, 20), (0, 8), 3, 0.0),
                                          "tree/levels": costmodel.Fit((math.log(4.0), 0, 0, 0, 0), (0, 20), (0, 8), 3, 0.0)}})
    rows = [{"robot": "ur10", "solver": "native", "config": "native", "B": 1, "ms": 1.0, "gate": {"passed": True}},
            {"robot": "ur10", "solver": "native", "config": "native", "B": 16, "ms": 4.0, "gate": {"passed": True}},
            {"robot": "ur10", "solver": "branch", "config": "tree/levels", "B": 1, "ms": 8.0, "gate": {"passed": True}},
            {"robot": "ur10", "solver": "branch", "config": "tree/levels", "B": 16, "ms": 1.0, "gate": {"passed": False}},
            {"robot": "ur10", "solver": "branch", "config": "tree/serial", "B": 1, "ms": 1.0, "gate": {"passed": True}}]
    path = tmp_path / "ik.json"
    path.write_text(json.dumps({"machine": {"gpu": "X"}, "protocol": {"starts": 17}, "robot_info": {"ur10": {"n_dofs": 6}}, "rows": rows}))
    out = fit_script.check(model, [path])
    assert out["per_config"]["native"] == {"n": 2, "median_ratio": pytest.approx(1.25), "worst_ratio": pytest.approx(2.0)}
    assert out["per_config"]["tree/levels"] == {"n": 1, "median_ratio": pytest.approx(0.5), "worst_ratio": pytest.approx(0.5)}
    assert "tree/serial" not in out["per_config"]  # no fit: no prediction
    assert out["overall"]["n"] == 3 and out["overall"]["median_ratio"] == pytest.approx(0.5)
    assert out["overall"]["worst_ratio"] == pytest.approx(2.0)  # 2.0 and 0.5 are as far from 1: the first found


def test_rank_puts_predicted_configurations_first():
    model = costmodel.CostModel({"cpu": {"tree/levels": costmodel.Fit((math.log(5.0), 0, 0, 0, 0), (0, 20), (0, 8), 3, 0.0),
                                         "tree/serial": costmodel.Fit((math.log(2.0), 0, 0, 0, 0), (0, 20), (0, 8), 3, 0.0)}})
    names = ["dense/levels", "tree/levels", "tree/serial", "dense/serial"]
    ranked = model.rank([configs.parse(n) for n in names], 68, 6, cuda=False)
    assert [c.name for c, _ in ranked] == ["tree/serial", "tree/levels", "dense/levels", "dense/serial"]
    assert [ms for _, ms in ranked][:2] == pytest.approx([2.0, 5.0]) and ranked[2][1] is None
    with pytest.raises(ValueError, match="not a newton-branch cost model"):
        costmodel.CostModel.from_dict({"format": "something else"})


# -- the tuning cache --------------------------------------------------------------------------------


def _entry(rows, winner="tree/levels", structure=STRUCTURE, device="cpu", **key):
    k = tuning.cell_key(structure, rows, None, device)
    k.update(key)
    return {"key": k, "robot": "ur10", "batch": rows // 17, "winner": winner, "winner_ms": 1.0,
            "candidates": [{"configuration": winner, "ms": 1.0, "gate_passed": True},
                           {"configuration": "dense/serial", "ms": 2.0, "gate_passed": True},
                           {"configuration": "tree/serial", "ms": 0.5, "gate_passed": False}]}


def test_cache_round_trip_and_nearest_cell(tmp_path):
    path = tmp_path / "t.json"
    tc = tuning.TuningCache(path)
    assert tc.entries == [] and tc.ignored is None
    for rows, w in ((34, "tree/levels"), (272, "dense/serial"), (4352, "tree/paths")):
        tc.record(_entry(rows, w))
    tc.record(_entry(34, "tree/fused"))  # same key: replaces
    tc.record(_entry(68, "dense/levels", device_name="another CPU"))  # another device: never matched here
    tc.save()
    again = tuning.TuningCache(path)
    assert len(again.entries) == 4
    pick = lambda rows: again.lookup(tuning.cell_key(STRUCTURE, rows, None, "cpu"))["winner"]  # noqa: E731
    assert pick(34) == "tree/fused" and pick(68) == "tree/fused" and pick(136) == "dense/serial" and pick(100000) == "tree/paths"
    assert again.lookup(tuning.cell_key("1" * 64, 34, None, "cpu")) is None
    assert again.lookup({**tuning.cell_key(STRUCTURE, 34, None, "cpu"), "versions": {"newton_branch": "0.0.0"}}) is None
    assert again.lookup(tuning.cell_key(STRUCTURE, 34, 8, "cpu")) is None  # frames differ
    # export one robot's entries on this device, import them into a fresh cache
    n = again.export(tmp_path / "ur10-cpu.json", robot="ur10", device_name="cpu")
    assert n == 3
    fresh = tuning.TuningCache(tmp_path / "fresh.json")
    assert fresh.merge_file(tmp_path / "ur10-cpu.json") == 3
    assert sorted(e["winner"] for e in fresh.entries) == ["dense/serial", "tree/fused", "tree/paths"]
    with pytest.raises(ValueError, match="no such file"):
        fresh.merge_file(tmp_path / "missing.json")


@pytest.mark.parametrize("content, why", [
    ("{not json", "not readable as JSON"),
    (json.dumps({"format": "someone else's cache", "version": 1, "entries": []}), "not a newton-branch tuning cache"),
    (json.dumps([1, 2, 3]), "not a newton-branch tuning cache"),
    (json.dumps({"format": tuning.FORMAT, "version": 99, "entries": []}), "version 99"),
    (json.dumps({"format": tuning.FORMAT, "version": 1, "entries": [{"key": {"rows": 3}, "winner": "tree/levels"}]}), "malformed"),
])
def test_a_corrupt_or_foreign_cache_is_ignored_with_a_warning(tmp_path, content, why):
    path = tmp_path / "t.json"
    path.write_text(content)
    with pytest.warns(tuning.TuningCacheWarning, match=why):
        tc = tuning.TuningCache(path)
    assert tc.entries == [] and why in tc.ignored
    with pytest.warns(tuning.TuningCacheWarning):
        config, info = choose(Request(STRUCTURE, 34, 6, "cpu", Asked(cache=path)))
    assert info["source"] in ("cost model", "rule")


def test_choose_given_then_tuned_then_cost_model_then_rule(tmp_path, monkeypatch):
    path = tmp_path / "t.json"
    tc = tuning.TuningCache(path)
    tc.record(_entry(34, "tree/levels"))
    tc.save()
    config, info = choose(Request(STRUCTURE, 34, 6, "cpu", Asked(order="dense", schedule="paths", cache=path)))
    assert (config.name, info["source"]) == ("dense/paths", "given")
    config, info = choose(Request(STRUCTURE, 34, 6, "cpu", Asked(cache=path)))
    assert (config.name, info["source"]) == ("tree/levels", "tuned") and "this cell" in info["why"]
    config, info = choose(Request(STRUCTURE, 272, 6, "cpu", Asked(cache=path)))
    assert (config.name, info["source"]) == ("tree/levels", "tuned") and "nearest tuned cell (34 rows" in info["why"]
    # a fixed order the winner lacks: the fastest gate-passing timed candidate within it
    config, info = choose(Request(STRUCTURE, 34, 6, "cpu", Asked(order="dense", cache=path)))
    assert (config.name, info["source"]) == ("dense/serial", "tuned")
    # excluded or filtered out of every timed candidate: the cost model
    config, info = choose(Request(STRUCTURE, 34, 6, "cpu", Asked(schedule="serial", specialize=True, cache=path)))
    assert info["source"] == "cost model" and config.schedule == "serial" and config.specialize
    config, info = choose(Request("1" * 64, 34, 6, "cpu", Asked(cache=path), exclude=("tree/serial+specialize",)))
    assert info["source"] == "cost model" and config.name != "tree/serial+specialize"
    # nothing predicted (a model without measurements): the rule
    monkeypatch.setattr(costmodel, "_SHIPPED", costmodel.CostModel({}))
    fallback = configs.parse("tree/paths")
    config, info = choose(Request("1" * 64, 34, 6, "cpu", Asked(cache=path), fallback=fallback))
    assert (config.name, info["source"]) == ("tree/paths", "rule")
    config, info = choose(Request("1" * 64, 34, 6, "cpu", Asked(order="dense", cache=path), fallback=fallback))
    assert info["source"] == "rule" and config.order == "dense", "a fallback outside what is fixed gives way"
    with pytest.raises(ValueError, match="no configuration fits"):
        choose(Request(STRUCTURE, 34, 6, "cpu", Asked(schedule="levels", specialize=True, cache=path)))


def test_trajectory_auto_goes_through_choose_with_the_time_axis(tmp_path, monkeypatch):
    """``adapters.trajectory.choose_configuration`` (``tuning.trajectory``'s) is ``tuning.choose`` over the
    trajectory search space, reading the cache cell of its frames: given, the tuned winner, the fastest
    gate-passing candidate of a fixed time axis, and else the paper's rule (never the single-frame cost model)."""
    from newton_branch.adapters import trajectory as tj

    fit = costmodel.Fit((-9.0, 0.0, 0.0, 0.0, 0.0), (0.0, 20.0), (0.0, 10.0), 2, 0.0)  # a prediction that would win
    monkeypatch.setattr(costmodel, "_SHIPPED", costmodel.CostModel({"cpu": {"chrono/cooperative": fit}}))
    path = tmp_path / "t.json"
    problem = frames_problem(4)
    structure = symbolic.of(problem).structure_hash(instances=False)

    def chosen(batch, frames, **asked):
        config, info = tj.choose_configuration(problem, batch, "cpu", Asked(cache=path, frames=frames, **asked))
        return config.solver_options(), info

    tc = tuning.TuningCache(path)
    tc.record({"key": tuning.cell_key(structure, 4, 8, "cpu"), "winner": "cyclic/fused", "winner_ms": 1.0,
               "candidates": [{"configuration": "cyclic/fused", "ms": 1.0, "gate_passed": True},
                              {"configuration": "chrono/cooperative", "ms": 3.0, "gate_passed": True},
                              {"configuration": "chrono/fused", "ms": 2.0, "gate_passed": False}]})
    tc.record(_entry(4, "tree/paths", structure=structure))  # a single-frame cell of the same structure: not this horizon's
    tc.save()
    kw, info = chosen(4, 8, time="chrono", schedule="levels")
    assert (kw, info["source"], info["configuration"]) == ({"time": "chrono", "schedule": "levels"}, "given", "chrono/levels")
    kw, info = chosen(4, 8)
    assert (kw, info["source"]) == ({"time": "cyclic", "schedule": "fused"}, "tuned") and "this cell" in info["why"], info
    kw, info = chosen(16, 8, time="chrono")
    assert (kw, info["source"]) == ({"time": "chrono", "schedule": "cooperative"}, "tuned"), info
    assert "nearest tuned cell (4 rows" in info["why"] and "time='chrono'" in info["why"]
    kw, info = chosen(4, 16)  # another horizon: untuned
    assert (kw, info["source"]) == ({"time": "cyclic", "schedule": "fused"}, "rule") and "paper's trajectory map" in info["why"]
    kw, info = chosen(256, 16, schedule="serial")
    assert (kw, info["source"]) == ({"time": "chrono", "schedule": "serial"}, "rule")
    assert tj.candidates(cuda=False) == ["chrono/fused", "chrono/cooperative", "cyclic/fused", "cyclic/cooperative"]
    assert [configs.parse(c, times=True).name for c in tj.candidates(cuda=True)] == tj.candidates(cuda=True)


def test_one_policy_per_application_one_signature_one_configuration_type(tmp_path):
    """``tuning.ik``, ``tuning.contact`` and ``tuning.trajectory``: one ``choose_configuration(problem, batch, device,
    asked)`` each, returning a ``Configuration`` and its info (with ``structure`` and ``rows``); the dofs and the
    structure are read from the problem, a trajectory's horizon from ``Asked``; what may be asked is checked."""
    import inspect

    from newton_branch.tuning import contact, ik, trajectory

    robot = br.Articulation.from_newton(loaded("ur10").model)
    problem = ik_problem(robot, instances=2).problem
    structure = symbolic.of(problem).structure_hash(instances=False)
    untuned = Asked(cache=tmp_path / "none.json")
    for policy, prob, asked in ((ik, problem, untuned), (contact, problem, untuned),
                                (trajectory, frames_problem(2), Asked(cache=tmp_path / "none.json", frames=8))):
        assert list(inspect.signature(policy.choose_configuration).parameters) == ["problem", "batch", "device", "asked"]
        config, info = policy.choose_configuration(prob, 2, "cpu", asked)
        assert isinstance(config, configs.Configuration) and info["configuration"] == config.name and info["rows"] == 2, info
        assert info["structure"] == symbolic.of(prob).structure_hash(instances=False)
    config, info = ik.choose_configuration(problem, 2, "cpu", untuned)
    assert info["structure"] == structure and f"2 rows x {robot.n_dofs} dofs" in info["why"], info
    config, info = contact.choose_configuration(problem, 2, "cpu", untuned)
    assert (config.name, info["source"]) == ("dense/levels", "rule") and f"2 instances x {robot.n_dofs} dofs" in info["why"], info
    with pytest.raises(ValueError, match="needs the horizon"):
        trajectory.choose_configuration(frames_problem(2), 2, "cpu", untuned)
    with pytest.raises(ValueError, match="binds 0 joint-tangent sets"):
        ik.choose_configuration(frames_problem(2), 2, "cpu", untuned)
    assert ik.check(Asked(schedule="levels")).specialize is False  # a schedule given alone: its table-driven kernels
    with pytest.raises(ValueError, match="IKOptimizerBranch: order 'banded'; choose one of tree, dense or 'auto'"):
        ik.check(Asked(order="banded"))
    with pytest.raises(ValueError, match="TrajectoryIKBranch: time 'sideways'; choose one of chrono, cyclic or 'auto'"):
        trajectory.check(Asked(time="sideways"))
    with pytest.raises(ValueError, match=r"\+specialize needs"):
        contact.check(Asked(schedule="levels", specialize=True))


def test_the_structure_key_is_one_for_every_batch():
    robot = br.Articulation.from_newton(__import__("conftest").loaded("ur10").model)
    small, large = (symbolic.of(ik_problem(robot, instances=b).problem) for b in (2, 64))
    assert small.structure_hash() != large.structure_hash()
    assert small.structure_hash(instances=False) == large.structure_hash(instances=False)
    other = symbolic.of(ik_problem(robot, instances=2, end_effectors=[robot.n_bodies - 2]).problem)
    assert other.structure_hash(instances=False) != small.structure_hash(instances=False)


# -- the adapter's auto, and the commands ------------------------------------------------------------


def test_auto_reads_the_cache_and_says_so(tmp_path, capsys):
    """``newton-branch ik`` with a cache of another machine's format: warned, ignored, the cost model
    chooses; with a cache holding this cell: the cached winner runs and the summary says so."""
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "newton-branch tuning cache", "version": 1, "entries": "oops"}')
    with pytest.warns(tuning.TuningCacheWarning, match="malformed"):
        assert cli.main(["ik", "ur10", "--batch", "2", "--device", "cpu", "--tuning-cache", str(bad), "--json", "--repeats", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["configuration"]["source"] == "cost model", out["configuration"]
    good = tmp_path / "good.json"
    tc = tuning.TuningCache(good)
    tc.record(_entry(34, "tree/paths", structure=out["configuration"]["structure"]))
    tc.save()
    assert cli.main(["ik", "ur10", "--batch", "2", "--device", "cpu", "--tuning-cache", str(good), "--repeats", "1"]) == 0
    text = capsys.readouterr().out
    assert "solver      branch (tree plan, paths schedule)" in text and "chosen by   tuned: the tuning cache's winner for this cell" in text


@pytest.mark.parametrize("argv, message", [
    (["tune", "ur10", "--batch", "0"], "batches [0]"),
    (["tune", "ur10", "--batch", "2", "--budget", "-1"], "budget -1.0"),
    (["tune", "ur10", "--batch", "2", "--frames", "1"], "a trajectory has at least 2 frames"),
    (["tune", "ur10", "--batch", "2", "--frames", "8", "--candidates", "tree/serial"], "trajectory configuration 'tree/serial'"),
    (["tune", "ur10", "--batch", "2", "--candidates", "tree/levels+specialize"], "+specialize needs"),
    (["tune", "ur10"], "give --batch"),
    (["tune", "ur10", "--batch", "2", "--ee", "no_such_link"], "no_such_link"),
])
def test_tune_refuses_bad_input_before_compiling(argv, message, capsys, tmp_path):
    assert cli.main([*argv, "--device", "cpu", "--cache", str(tmp_path / "t.json")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "t.json").exists()


@pytest.mark.slow
def test_tune_then_ik_uses_the_cached_winner(tmp_path, monkeypatch, capsys):
    """The issue's demonstration, with the default cache path pointed at a temporary file."""
    path = tmp_path / "tuning.json"
    monkeypatch.setenv(tuning.ENV, str(path))
    assert cli.main(["tune", "ur10", "--batch", "2", "4", "--device", "cpu", "--budget", "120", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert path.is_file() and record["cache"] == str(path)
    assert record["elapsed_s"] < 120 + 60, "one candidate may overrun its share, not the budget by minutes"
    cells = {c["batch"]: c for c in record["cells"]}
    assert cells[2]["winner"] is not None, cells[2]
    for c in cells.values():
        timed = [x for x in c["candidates"] if "ms" in x]
        if c["winner"]:
            best = min((x for x in timed if x["gate_passed"]), key=lambda x: x["ms"])
            assert c["winner"] == best["configuration"] and c["winner_ms"] == best["ms"]
        assert len(timed) + len(c["pruned"]) + len(c["skipped"]) + sum("error" in x for x in c["candidates"]) == len(configs.candidates(cuda=False))
    cached = tuning.TuningCache(path)
    assert {e["batch"] for e in cached.entries} == {b for b, c in cells.items() if c["winner"]}

    assert cli.main(["ik", "ur10", "--batch", "4", "--device", "cpu", "--json", "--repeats", "1"]) == 0
    summary = json.loads(capsys.readouterr().out)
    conf = summary["configuration"]
    assert conf["source"] == "tuned", conf
    entry = cached.lookup(tuning.cell_key(conf["structure"], 68, None, "cpu"))
    assert conf["configuration"] == entry["winner"]
    assert f"{summary['plan']}/{summary['schedule']}" in conf["configuration"]

    # the tuned configuration passes the matched-accuracy gate against native on the same problems
    source = resolve_robot("ur10")
    prep = scenes.prepare(Scene(name="ur10", robot=source.path, end_effectors=source.end_effectors, batch=4, seed=3), "cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("error", tuning.TuningCacheWarning)
        tuned = scenes.solve(prep, "branch", {}, repeats=1)
    assert tuned.solver_obj.configuration["source"] == "tuned"
    passed, reason = gate(tuned, scenes.solve(prep, "native", {}, repeats=1))
    assert passed, reason


def test_pruning_by_compile_time_and_plan_storage():
    from newton_branch.adapters.ik import DENSE_REGISTER_FRONT_MAX_DOFS, SPECIALIZE_MAX_DOFS
    from newton_branch.apps.tune import _pruned

    serial = configs.parse("tree/serial+specialize")
    big = SPECIALIZE_MAX_DOFS + 1
    assert "minutes of cold compile" in _pruned(serial, 17, big, None, None, cuda=False)
    assert _pruned(serial, 17, big, None, None, cuda=True) is None
    assert _pruned(configs.parse("tree/instance_blocks+specialize"), 17, big, None, None, cuda=False) is None
    for name in ("dense/serial+specialize", "dense/instance_blocks+specialize"):
        for cuda in (False, True):
            assert "register front" in _pruned(configs.parse(name), 17, big, None, None, cuda=cuda), (name, cuda)
            assert _pruned(configs.parse(name), 17, SPECIALIZE_MAX_DOFS, None, None, cuda=False) is None
        assert "register front" in _pruned(configs.parse(name), 17, DENSE_REGISTER_FRONT_MAX_DOFS + 1, None, None, cuda=True)
        assert _pruned(configs.parse(name), 17, DENSE_REGISTER_FRONT_MAX_DOFS, None, None, cuda=True) is None
    assert _pruned(configs.parse("dense/fused+specialize"), 17, big, None, None, cuda=True) is None

    class Planned:  # a plan's report, as the pruning reads it
        def __init__(self, n_bytes):
            self.n_bytes = n_bytes

        def report(self):
            return type("Report", (), {"as_dict": lambda _self: {"storage_bytes_total": self.n_bytes}})()

    plans = {"tree": Planned(3 * 2**30), "dense": Planned(2**20)}.__getitem__
    assert "exceeds the device's free 1.00 GiB" in _pruned(configs.parse("tree/levels"), 17, 6, plans, 2**30, cuda=True)
    assert _pruned(configs.parse("dense/levels"), 17, 6, plans, 2**30, cuda=True) is None


@pytest.mark.parametrize("name", ["ur10", "h1"])
@pytest.mark.parametrize("native_s", [None, 1.0])
def test_pruning_by_predicted_compile_time_of_the_generated_text(name, native_s, monkeypatch):
    """On CUDA the plan-specialised serial and instance-blocks modules are pruned where the text the
    generator would write predicts a longer cold NVRTC compile than native's first call
    (``tuning.compile_bound``): with the measured bound both are kept on the UR10 and the H1; with native
    predicted at 1 s both are pruned, naming both predictions; the tile schedules' small modules are kept
    either way; the CPU is not judged by the CUDA model."""
    import functools

    import newton_branch as br
    from newton_branch.apps.problems import default_end_effectors, ik_problem
    from newton_branch.apps.tune import _pruned
    from newton_branch.tuning import compile_bound

    if native_s is not None:
        monkeypatch.setattr(compile_bound, "NATIVE_COLD_COMPILE_S", (native_s, 0.0))
    robot = loaded(name).articulation
    ik = ik_problem(robot, instances=17, end_effectors=list(default_end_effectors(robot)))
    plan_of = functools.cache(lambda order: br.plan(ik.problem, getattr(br.order, order)(ik.u)))
    for schedule in ("serial", "instance_blocks"):
        c = configs.parse(f"tree/{schedule}+specialize")
        seconds = compile_bound.predicted_cold_compile_seconds(c, plan_of)
        why = _pruned(c, 17, robot.n_dofs, plan_of, None, cuda=True)
        assert (why is None) == (native_s is None), (schedule, seconds, why)
        if native_s is not None:
            assert f"about {seconds:.0f} s of cold NVRTC compile" in why and "native's first call" in why
        assert _pruned(c, 17, min(robot.n_dofs, 32), plan_of, None, cuda=False) is None
    assert _pruned(configs.parse("tree/fused+specialize@64"), 17, robot.n_dofs, plan_of, None, cuda=True) is None
