"""bench/trajectory.py smoke run on the CPU: one robot, two batch sizes, one horizon, two branch
configurations: the JSON's keys, a gate verdict on every branch row, the winners and the plot."""

from __future__ import annotations

import json

import pytest
from conftest import load_script

pytest.importorskip("matplotlib")


def test_smoke_run_writes_json_and_png(tmp_path):
    bench = load_script("bench/trajectory.py")
    out = tmp_path / "trajectory"
    argv = ["--device", "cpu", "--robots", "ur10", "--problems", "1", "2", "--frames", "6",
            "--configs", "cyclic/fused@64", "chrono/serial", "--iterations", "8", "--out", str(out)]
    assert bench.main(argv) == 0
    result = json.loads((out / "trajectory.json").read_text())
    assert (out / "trajectory.png").stat().st_size > 0
    for key in ("benchmark", "machine", "protocol", "robots", "problems", "frames", "configs", "rows", "winners", "stopped"):
        assert key in result, key
    assert {"date", "device", "versions"} <= set(result["machine"]) and result["protocol"]["iterations"] == 8
    rows = result["rows"]
    assert {(r["B"], r["config"]) for r in rows} == {(B, c) for B in (1, 2) for c in ("native", "cyclic/fused@64", "chrono/serial")}
    for row in rows:
        assert row["status"] == "ok" and row["ms"] > 0 and row["linear_gate"]["passed"], row
        if row["config"] != "native":
            assert row["gate"]["passed"], row
    assert set(result["winners"]) == {"ur10/1/6", "ur10/2/6"}
    assert all(w["config"] in ("cyclic/fused@64", "chrono/serial") for w in result["winners"].values())


def test_bad_config_names_the_form():
    bench = load_script("bench/trajectory.py")
    with pytest.raises(ValueError, match=r"write TIME/SCHEDULE\[@BLOCK_DIM\]"):
        bench.parse_config("cyclic")
    with pytest.raises(ValueError, match="time one of chrono, cyclic"):
        bench.parse_config("sideways/fused@64")
