"""bench/solve_map.py: configurations in the one spelling (``tuning.configs``), and the committed maps of
earlier runs (``fused_specialized``) still summarized and plotted, to the same numbers."""

from __future__ import annotations

import copy
import json

import pytest

from bench import solve_map as bench
from bench.common import ROOT
from newton_branch.tuning import configs


def test_every_schedule_is_a_configuration_of_the_one_grammar():
    for plan in bench.PLANS:
        for schedule in bench.SCHEDULES:
            config = bench.configuration(plan, schedule)
            assert config.name == f"{plan}/{schedule}" and configs.parse(config.name) == config
    assert bench.configuration("tree", "fused_specialized").name == "tree/fused+specialize"
    assert bench.schedule_name("serial_specialized") == "serial+specialize" and bench.schedule_name("levels") == "levels"
    assert len(bench.configurations({"schedules": list(bench.CANDIDATES), "rows": []})) == 16
    assert set(bench.LETTER) == set(bench.SCHEDULES)


@pytest.mark.parametrize("card", ["h100", "h200"])
def test_the_committed_maps_read_in_the_one_spelling(card, tmp_path):
    pytest.importorskip("matplotlib")
    old = json.loads((ROOT / "bench" / "results" / card / "solve_map.json").read_text())
    again = bench.summarize(copy.deepcopy(old))
    spelled = {bench.configuration(*k.split("/")).name: v for k, v in old["fixed_configurations"].items()}
    assert set(again["fixed_configurations"]) == set(spelled)
    for name, v in spelled.items():  # the same numbers, to summation order
        assert again["fixed_configurations"][name] == pytest.approx(v, rel=1e-12), name
    assert again["best_fixed_configuration"] == old["best_fixed_configuration"]
    assert all("_specialized" not in k for k in again["fixed_configurations"])
    for robot, r in again["per_robot"].items():
        configs.parse(r["best_fixed_configuration"])
        if robot in old.get("per_robot", {}):
            assert r["geomean"] == pytest.approx(old["per_robot"][robot]["geomean"], rel=1e-12)
    bench.plot(again, tmp_path / "map.png")
    assert (tmp_path / "map.png").stat().st_size > 0
