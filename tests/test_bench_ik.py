"""bench/ik.py smoke run on the CPU: one tiny robot, two batch sizes, one branch configuration.

Checks the JSON's keys, that every row carries a gate verdict and that the plot is written; the
numbers themselves are the benchmark's business (GPU), not the tests'.
"""

from __future__ import annotations

import json

import pytest

from bench import ik as bench

pytest.importorskip("matplotlib")


def test_smoke_run_writes_json_and_png(tmp_path):
    out = tmp_path / "ik"
    argv = ["--device", "cpu", "--robots", "ur10", "--batches", "1", "2",
            "--configs", "tree/serial", "--warm", "1", "--timed", "2", "--out", str(out)]
    assert bench.main(argv) == 0
    result = json.loads((out / "ik.json").read_text())
    assert (out / "ik.png").stat().st_size > 0
    for key in ("benchmark", "machine", "protocol", "robots", "batches", "configs", "robot_info", "pk", "notes", "rows",
                "winners", "ratios", "compile", "gate_failures", "stopped"):
        assert key in result, key
    assert result["protocol"]["starts"] == 17 and result["protocol"]["iterations"] == 24
    assert result["protocol"]["cuda_graph"] is False and "eager" in result["protocol"]["timing"]
    assert {"date", "device", "versions"} <= set(result["machine"])
    rows = result["rows"]
    assert {(r["B"], r["config"]) for r in rows} == {(B, c) for B in (1, 2) for c in ("native", "tree/serial")}
    for row in rows:
        assert isinstance(row["gate"]["passed"], bool) and row["gate"]["reason"], row
        if row["solver"] == "branch":  # the problem-by-problem comparison with native of the cell
            pp = row["gate"]["per_problem"]
            assert pp["problems"] == row["B"] and 0 <= pp["worse"] <= row["B"] and 0 <= pp["cost_worse"] <= row["B"], pp
        assert not row.get("error"), row["error"]
        assert row["ms"] > 0 and row["replays"] == 2 and row["timing"] == "eager"
        assert row["compile_state"] in ("cold", "warm")
        for k in ("position_median", "position_p95", "position_max", "rotation_max", "limit_max", "success_rate", "cost_sum"):
            assert k in row["metrics"], k
    branch = [r for r in rows if r["solver"] == "branch"]
    assert all("modules_compiled" in r and "modules_cached" in r and "load_seconds" in r for r in branch)
    assert set(result["ratios"]) == {"ur10/1", "ur10/2"}
    for key, win in result["winners"].items():
        assert win["config"] == "tree/serial" and result["ratios"][key]["branch_best_over_native"] > 0
    assert set(result["compile"]) == {"ur10/native", "ur10/tree/serial"}

    # merging a run with itself gives the same rows (a later part's row replaces an earlier one)
    merged = tmp_path / "merged"
    assert bench.main(["--merge", str(out / "ik.json"), str(out / "ik.json"), "--out", str(merged)]) == 0
    again = json.loads((merged / "ik.json").read_text())
    assert len(again["rows"]) == len(rows) and (merged / "ik.png").is_file()

    # the tuner's candidates join as rows (source "tuner"); an auto row is compared with the fastest other row
    base = json.loads((out / "ik.json").read_text())
    serial = next(r for r in base["rows"] if r["B"] == 1 and r["config"] == "tree/serial")
    base["rows"].append({**serial, "config": "auto", "ms": 2.0, "configuration": {"configuration": "tree/levels", "source": "tuned"}})
    (tmp_path / "with_auto.json").write_text(json.dumps(base))
    record = {"robot": "ur10", "device_name": "cpu", "elapsed_s": 12.5, "stopped": False, "cells": [
        {"batch": 1, "rows": 17, "native_ms": 9.0, "winner": "tree/levels", "winner_ms": 1.6, "seconds": 6.0, "pruned": [], "skipped": ["tree/paths"],
         "candidates": [{"configuration": "tree/levels", "ms": 1.6, "compile_s": 1.0, "gate_passed": True, "gate": ""},
                        {"configuration": "dense/levels", "ms": 1.0, "compile_s": 1.0, "gate_passed": False, "gate": "cost 1% above native"},
                        {"configuration": "dense/paths", "error": "ValueError: no"}]}]}
    (tmp_path / "tune-ur10.json").write_text(json.dumps(record))
    tuned = tmp_path / "tuned"
    assert bench.main(["--merge", str(tmp_path / "with_auto.json"), "--tuner-records", str(tmp_path / "tune-ur10.json"), "--out", str(tuned)]) == 0
    res = json.loads((tuned / "ik.json").read_text())
    from_tuner = [r for r in res["rows"] if r.get("source") == "tuner"]
    assert {r["config"] for r in from_tuner} == {"tree/levels", "dense/levels", "dense/paths"}
    assert next(r for r in from_tuner if r["config"] == "dense/paths")["gate"]["passed"] is False
    assert {"tree/levels", "dense/levels", "auto"} <= set(res["configs"])
    assert res["tuning"]["ur10"]["elapsed_s"] == 12.5 and res["tuning"]["ur10"]["cells"]["1"]["skipped"] == ["tree/paths"]
    ratio = res["ratios"]["ur10/1"]
    fastest = min([1.6, serial["ms"]])  # dense/levels failed its gate, dense/paths errored: not candidates
    assert ratio["auto_config"] == "tree/levels" and ratio["fastest_candidate_ms"] == pytest.approx(fastest)
    assert ratio["auto_over_fastest_candidate"] == pytest.approx(2.0 / fastest)
    assert ratio["auto_over_native"] == pytest.approx(2.0 / ratio["native_ms"])
    assert "auto_ms" not in res["ratios"]["ur10/2"]


def test_cold_compile_table_compares_each_configuration_with_native(tmp_path):
    """``bench/cold_compile.py``: per robot, the first cold row of native and of each configuration
    (construction + first call), its ratio to native's, and whether what ``auto`` chose stayed within it."""
    import json

    from bench import cold_compile

    cold = {"machine": {"gpu": "GPU X"}, "rows": [
        {"robot": "h1", "solver": "native", "config": "native", "B": 1, "compile_s": 1.0, "first_call_s": 99.0, "compile_state": "cold"},
        {"robot": "h1", "solver": "branch", "config": "tree/serial+specialize", "B": 1, "compile_s": 40.0, "first_call_s": 10.0, "compile_state": "cold"},
        {"robot": "h1", "solver": "branch", "config": "tree/levels", "B": 1, "compile_s": 150.0, "first_call_s": 0.0, "compile_state": "cold"},
        {"robot": "h1", "solver": "branch", "config": "tree/levels", "B": 16, "compile_s": 0.1, "first_call_s": 0.1, "compile_state": "warm"}]}
    sweep = {"rows": [{"robot": "h1", "solver": "branch", "config": "auto", "B": 1, "configuration": {"configuration": "tree/serial+specialize"}},
                      {"robot": "h1", "solver": "branch", "config": "auto", "B": 16, "configuration": {"configuration": "tree/serial+specialize"}}]}
    t = cold_compile.table([cold], sweep)["h1"]
    assert t["native_s"] == 100.0 and t["configs"]["tree/serial+specialize"] == {"seconds": 50.0, "over_native": 0.5}
    assert t["configs"]["tree/levels"]["over_native"] == 1.5 and t["chosen"] == ["tree/serial+specialize"]
    assert t["chosen_within_native"] is True
    sweep["rows"][1]["configuration"]["configuration"] = "tree/levels"
    assert cold_compile.table([cold], sweep)["h1"]["chosen_within_native"] is False
    (tmp_path / "c.json").write_text(json.dumps(cold))
    (tmp_path / "s.json").write_text(json.dumps(sweep))
    assert cold_compile.main([str(tmp_path / "c.json"), "--chosen", str(tmp_path / "s.json"), "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "cold_compile.png").is_file()
