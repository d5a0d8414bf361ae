"""bench/ik.py smoke run on the CPU: one tiny robot, two batch sizes, one branch configuration.

Checks the JSON's keys, that every row carries a gate verdict and that the plot is written; the
numbers themselves are the benchmark's business (GPU), not the tests'.
"""

from __future__ import annotations

import json

import pytest
from conftest import load_script

pytest.importorskip("matplotlib")


def _bench():
    return load_script("bench/ik.py")


def test_smoke_run_writes_json_and_png(tmp_path):
    bench = _bench()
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
