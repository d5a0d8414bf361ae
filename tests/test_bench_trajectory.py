"""bench/trajectory.py smoke run on the CPU: one robot, two batch sizes, one horizon, two branch
configurations: the JSON's keys, a gate verdict on every branch row, the winners and the plot."""

from __future__ import annotations

import json

import pytest

from bench import trajectory as bench

pytest.importorskip("matplotlib")


def test_smoke_run_writes_json_and_png(tmp_path):
    out = tmp_path / "trajectory"
    argv = ["--device", "cpu", "--robots", "ur10", "--problems", "1", "2", "--frames", "6",
            "--configs", "cyclic/fused@64", "chrono/serial", "--iterations", "8", "--profile", "--out", str(out)]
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
        assert "profile" not in row  # --profile records Warp's CUDA activity: CUDA rows only
        if row["config"] != "native":
            assert row["gate"]["passed"], row
    assert set(result["winners"]) == {"ur10/1/6", "ur10/2/6"}
    assert all(w["config"] in ("cyclic/fused@64", "chrono/serial") for w in result["winners"].values())


def test_bad_config_names_the_form():
    with pytest.raises(ValueError, match=r"write TIME/SCHEDULE\[@BLOCK_DIM\]"):
        bench.parse_config("cyclic")
    with pytest.raises(ValueError, match="time one of chrono, cyclic"):
        bench.parse_config("sideways/fused@64")


def test_robot_specs_weld_the_root_on_request():
    assert bench.robot_spec("g1") == ("g1", None) and bench.robot_spec("g1:fixed") == ("g1", False)
    with pytest.raises(ValueError, match="only suffix is ':fixed'"):
        bench.robot_spec("g1:floating")
    assert bench.task_of("g1:fixed", 8, 1).floating is False


def test_winners_rank_branch_rows_and_report_pyroki_apart():
    ok = {"status": "ok", "gate": {"passed": True}}
    cell = {"robot": "ur10", "B": 1, "T": 8}
    rows = [{**cell, "config": "native", "status": "ok", "ms": 4.0},
            {**cell, "config": "cyclic/fused@64", **ok, "ms": 2.0},
            {**cell, "config": "chrono/fused@64", "status": "ok", "gate": {"passed": False}, "ms": 1.0},  # fails its gate
            {**cell, "config": "pyroki/cg", **ok, "ms": 0.5},  # faster, yet never branch's winner
            {**cell, "config": "pyroki/cg_default", "status": "ok", "gate_ungated": {"passed": False}, "ms": 0.1}]
    w = bench.winners(rows)["ur10/1/8"]
    assert w["config"] == "cyclic/fused@64" and w["native_over_branch"] == 2.0
    assert w["pyroki_config"] == "pyroki/cg" and w["pyroki_over_branch"] == 0.25


def test_pyroki_rows_match_native_costs(tmp_path):
    """Where jax and the PyRoki sources are importable (bench/pyroki_kit.sh): the PyRoki row solves the
    same residuals (cost within the gate of native's) and passes its linear-solve gate."""
    from bench import pyroki_baseline as pb

    if pb.missing():
        pytest.skip(pb.missing())
    out = tmp_path / "trajectory"
    argv = ["--device", "cpu", "--robots", "ur10", "--problems", "1", "--frames", "6", "--configs", "cyclic/fused@64",
            "--pyroki", "cg", "--iterations", "8", "--out", str(out)]
    assert bench.main(argv) == 0
    rows = {r["config"]: r for r in json.loads((out / "trajectory.json").read_text())["rows"]}
    row = rows["pyroki/cg"]
    assert row["iterations"] == 8 and row["gate"]["passed"] and row["linear_gate"]["passed"], row


def test_merge_joins_split_runs_of_one_machine(tmp_path):
    machine = {"gpu": "NVIDIA H100 80GB HBM3", "driver": "580", "date": "2026-12-18"}
    cell = {"robot": "ur10", "B": 1, "status": "ok", "gate": {"passed": True}}
    a = {"machine": machine, "rows": [{**cell, "T": 8, "config": "native", "ms": 2.0}, {**cell, "T": 8, "config": "cyclic/fused@64", "ms": 1.0}]}
    b = {"machine": machine, "rows": [{**cell, "T": 8, "config": "cyclic/fused@64", "ms": 0.5},  # measured again: the later file wins
                                      {**cell, "T": 32, "config": "native", "ms": 3.0}]}
    paths = []
    for name, d in (("a", a), ("b", b)):
        paths.append(tmp_path / f"{name}.json")
        paths[-1].write_text(json.dumps(d))
    assert bench.main(["--merge", *map(str, paths), "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "trajectory.json").read_text())
    assert len(merged["rows"]) == 3 and merged["winners"]["ur10/1/8"]["branch_ms"] == 0.5 and merged["frames"] == [8, 32]
    assert (tmp_path / "m" / "trajectory.png").stat().st_size > 0
    b["machine"] = {**machine, "gpu": "NVIDIA H200"}
    paths[1].write_text(json.dumps(b))
    with pytest.raises(SystemExit, match="different machines"):
        bench.main(["--merge", *map(str, paths), "--out", str(tmp_path / "m2")])


def test_linear_gate_tool_gates_every_problem_with_its_float32_floor(tmp_path):
    """``bench/linear_gate.py``: one eager solve per row, the linear gate over every problem, the floor beside it."""
    from bench import linear_gate

    result = linear_gate.main(["--device", "cpu", "--robots", "ur10", "--problems", "3", "--frames", "6", "--configs", "cyclic/fused@64",
                               "--iterations", "4", "--out", str(tmp_path)])
    saved = json.loads((tmp_path / "linear_gate.json").read_text())
    assert saved["rows"] == json.loads(json.dumps(result["rows"])) and saved["machine"]["device"] == "cpu"
    assert [r["config"] for r in saved["rows"]] == ["native", "cyclic/fused@64"]
    for row in saved["rows"]:
        gate = row["linear_gate"]
        assert gate["problems"] == "all" and 0 <= gate["worst_problem"] < 3, gate
        assert 0.0 <= gate["float32_floor"]["worst_problem"] <= gate["float32_floor"]["max"], gate
        assert gate["relative_residual"] < 1e-4 and gate["passed"], gate  # a small, well-conditioned cell passes
