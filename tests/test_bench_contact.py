"""``bench/contact.py`` on the CPU: every row timed and its launches per step counted, every branch row and native/dense
itself gated against native/dense, ratios, the machine record, JSON and PNG written; a bad batch size refused before any scene is built."""

from __future__ import annotations

import json

import pytest

from bench import contact as bench


@pytest.mark.slow
def test_contact_bench_smoke_run(tmp_path):
    result = bench.main(["--device", "cpu", "--scenes", "smoke", "--batches", "2", "--configs", "dense/levels", "tree/levels",
                         "--profile", "--out", str(tmp_path)])
    saved = json.loads((tmp_path / "contact.json").read_text())
    assert saved["rows"] == json.loads(json.dumps(result["rows"]))
    assert (tmp_path / "contact.png").stat().st_size > 0
    names = [r["row"] for r in saved["rows"]]
    assert names == ["native/dense", "native/auto", "native/propagation", "native/propagation+cached", "branch dense/levels",
                     "branch tree/levels", "branch tree/levels propagation"]
    propagation = saved["rows"][-1]  # gated against native/propagation
    assert propagation["gate"]["passed"] and propagation["gate"]["replaced_sizes"] == [18], propagation["gate"]
    branch = saved["rows"][4]
    assert branch["gate"]["passed"], branch["gate"]
    assert branch["gate"]["replaced_sizes"] == [18] and branch["report"]["configuration"] == "dense/levels"
    native = saved["rows"][0]  # native against native: the gate's own check on two SolverSteel instances
    assert native["gate"]["passed"] and native["gate"]["worst_relative_difference"] == 0.0, native["gate"]
    assert "gate_run_to_run" not in native  # the CPU's row order is fixed: only CUDA adds the ordered-reservation gate
    for r in saved["rows"]:
        assert r["seconds_per_substep"] > 0 and r["cuda_graph"] is False and r["ratio_to_native_dense"] > 0
        launches = r["launches_per_step"]
        assert launches["launches"] == sum(launches["kernels"].values()) > 0, launches
        if r["row"].startswith("branch"):  # Steel's tau, qdd and row counts read in place: no gather or scatter around them
            assert not {"_gather_dofs", "_scatter_dofs", "_world_row_counts"} & set(launches["kernels"]), launches
        assert "profile" not in r  # --profile records Warp's CUDA activity: CUDA rows only
    assert saved["machine"]["versions"]["newton"] == "1.8.0"
    # a sweep split into two calls: --merge joins them (the second run here is the first at another B)
    other = dict(saved, rows=[dict(r, B=3) for r in saved["rows"]])
    (tmp_path / "part2").mkdir()
    (tmp_path / "part2" / "contact.json").write_text(json.dumps(other))
    merged = bench.main(["--merge", str(tmp_path / "contact.json"), str(tmp_path / "part2" / "contact.json"), "--out", str(tmp_path / "all")])
    assert sorted({(r["B"], r["row"]) for r in merged["rows"]}) == sorted({(B, n) for B in (2, 3) for n in names})
    assert (tmp_path / "all" / "contact.png").stat().st_size > 0


def test_contact_bench_refuses_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit):
        bench.main(["--batches", "0", "--out", str(tmp_path)])
    assert "B >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="order 'banded'"):
        bench.main(["--configs", "banded/levels", "--out", str(tmp_path)])
    assert not (tmp_path / "contact.json").exists()
