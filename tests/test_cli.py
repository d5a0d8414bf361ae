"""The ``newton-branch plan`` command: table and JSON output, errors."""

from __future__ import annotations

import json

import pytest

from newton_branch import assets
from newton_branch.apps.cli import main


def run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_plan_default_robot_prints_the_report(capsys):
    rc, out, _ = run(capsys, "plan")
    assert rc == 0
    assert "quadruped.urdf" in out and "12 bodies, 12 dofs, fixed root" in out
    assert "nnz(L)" in out and "fronts          12" in out


@pytest.mark.parametrize(
    "args,expected",
    [
        (["--order", "tree"], (30, 3, 11, 6, 224)),
        (["--order", "dense"], (1, 1, 1, 0, 630)),
        (["--order", "frames", "--frames", "128"], (128, 2, 128, 35, 236215)),
        (["--order", "frames", "--time", "cyclic", "--frames", "128"], (128, 3, 8, 70, 383215)),
    ],
)
@pytest.mark.parametrize("robot", ["g1", assets.robot("g1")], ids=["by name", "by path"])
def test_plan_g1_json(capsys, args, expected, robot):
    rc, out, _ = run(capsys, "plan", robot, "--floating", *args, "--json")
    assert rc == 0
    d = json.loads(out)
    assert (d["fronts"], len(d["classes"]), d["depth"], d["max_separator"], d["nnz_L"]) == expected
    assert d["storage_bytes"] > 0 and d["flops"] > 0 and d["dofs"] == 35 and d["free_roots"] == ["pelvis"]


@pytest.mark.parametrize(
    "args,message",
    [
        (["--order", "frames"], "--order frames needs a horizon"),
        (["--time", "cyclic"], "--time cyclic applies to --order frames only"),
        (["--frames", "1"], "--frames must be at least 2"),
        (["--ee", "no_such_link"], "end-effector link 'no_such_link': quadruped has no link of that name; its links (fixed-joint "
                                   "links merged into their parents): LF_HAA, LF_THIGH, LF_SHANK,"),
        (["/no/such/robot.urdf"], "robot file '/no/such/robot.urdf' does not exist"),
        (["g2"], "no robot named 'g2': the shipped robots are ur10, fr3, allegro, anymal, g1, g1_mjcf, g1_hands, g1_hands_mjcf, h1"),
        (["--instances", "1000", "--memory-budget", "1 MiB"], "over the memory_budget of 1.0 MiB"),
    ],
)
def test_plan_errors(capsys, args, message):
    rc, out, err = run(capsys, "plan", *args)
    assert rc == 2 and out == ""
    assert message in err
