"""``--compare native`` of ``ik`` and ``traj``: native's time, ours over native's, both success rates and the
matched-accuracy gate, native measured the same way in the same process on the same problems."""

from __future__ import annotations

import json
import re

import pytest
from test_scenes import run

from newton_branch.apps import compare


def _seed(rng) -> int:
    return int(rng.integers(1 << 30))


def test_ik_compare_native_reports_native_beside_ours(capsys, rng, tmp_path):
    """The JSON keys, their consistency (the ratio is the two medians' quotient), native's success equal to a
    run of native alone on the same seeded problems, the file beside ``--out`` holding them too, and the
    summary's lines."""
    seed = _seed(rng)
    args = ("ik", "ur10", "--batch", 3, "--seed", seed, "--repeats", 1, "--order", "tree", "--schedule", "serial")
    rc, out, err = run(capsys, *args, "--compare", "native", "--json", "--out", tmp_path / "q.npz")
    assert rc == 0, err
    s = json.loads(out)
    assert s["solver"] == "branch" and s["native_ms"] > 0 and 0.0 <= s["native_success"] <= 1.0
    assert s["ratio_to_native"] == pytest.approx(s["time_per_solve_s"] * 1e3 / s["native_ms"], rel=1e-12)
    assert s["compare"]["native_timing"] == s["timing"]  # the same protocol, worded the same
    assert s["compare"]["gate_passed"], s["compare"]["gate_reason"]
    assert "at most 0.2% above the reference's" in s["compare"]["gate_reason"] or "every quality metric" in s["compare"]["gate_reason"]
    assert json.loads((tmp_path / "q.json").read_text())["ratio_to_native"] == s["ratio_to_native"]
    assert "compared: ours" in err and err.index("compiling the branch solver") < err.index("compiling the native solver")
    rc, out, err = run(capsys, "ik", "ur10", "--batch", 3, "--seed", seed, "--repeats", 1, "--solver", "native", "--json")
    alone = json.loads(out)
    assert rc == 0 and alone["success_rate"] == s["native_success"] and alone["cost_total"] == s["compare"]["native_cost_total"]
    rc, out, err = run(capsys, *args, "--compare", "native")
    assert rc == 0, err
    labels = [line[:26].strip() for line in out.splitlines()]
    assert labels.index("time per solve") + 1 == labels.index("native") == labels.index("ours / native") - 1
    assert labels.index("matched accuracy") == labels.index("ours / native") + 1
    success = next(line for line in out.splitlines() if line.startswith("success"))
    assert re.fullmatch(r"success \(1 mm, 0.01 rad\)  [\d.]+% \([0-3]/3\); native [\d.]+% \([0-3]/3\)", success), success
    assert "(below 1: ours faster)" in next(line for line in out.splitlines() if line.startswith("ours / native"))


def test_traj_compare_native_reports_native_beside_ours(capsys, rng):
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 4, "--problems", 1, "--iterations", 4, "--seed", _seed(rng),
                       "--compare", "native", "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert s["ratio_to_native"] == pytest.approx(s["time_per_solve_s"] * 1e3 / s["native_ms"], rel=1e-12)
    assert 0.0 <= s["success_rate"] <= 1.0 and 0.0 <= s["native_success"] <= 1.0
    assert s["compare"]["gate_reason"].startswith("costs within") and "linear solve" in s["compare"]["gate_reason"]
    assert "building the native trajectory solver" in err


def test_the_comparison_lines_say_which_way_the_ratio_points():
    s = {"native_ms": 188.0, "ratio_to_native": 0.734, "compare": {"native_timing": "CPU wall time", "gate_passed": False,
                                                                    "gate_reason": "position_max 0.003 > 0.001 (+0.2% +0.001)"}}
    lines = compare.describe(s)
    assert lines[0].startswith("native                    188 ms, measured the same way in this process (CPU wall time)")
    assert lines[1] == "ours / native             0.734 (below 1: ours faster)"
    assert lines[2].startswith("matched accuracy          FAIL (the times are not at matched accuracy): position_max")
