"""The ``newton-branch ik`` command: summary, JSON and files, and bad input failing before any launch."""

from __future__ import annotations

import json

import numpy as np
import pytest
import warp as wp
from test_scenes import SUMMARY_KEYS, run

from newton_branch.adapters import ik
from newton_branch.apps import cli, scenes
from newton_branch.apps.cli import main
from newton_branch.apps.robots import load_robot


def _seed(rng) -> int:
    return int(rng.integers(1 << 30))


def test_ik_default_robot_prints_the_summary(capsys, rng):
    """No robot: Newton's bundled quadruped on the CPU, the paper's protocol, a summary on stdout and
    progress (with the cold-compile note and the compile time) on stderr."""
    rc, out, err = run(capsys, "ik", "--batch", 2, "--seed", _seed(rng), "--repeats", 1)
    assert rc == 0, err
    assert "robot       quadruped (12 dofs)" in out and "2 x 17 starts, 24 LM iterations" in out
    assert "site-packages" not in out  # the robot's name, not its path
    assert "LF_SHANK, RF_SHANK, LH_SHANK, RH_SHANK" in out and "on cpu" in out
    for label in ("position error [mm]", "rotation error [mrad]", "joint-limit violation", "success (1 mm, 0.01 rad)",
                  "time per solve", "compile"):
        assert label in out
    assert "minutes" in err and "Warp's kernel cache" in err and "2 problems" in err
    start = err.index("compiling the branch solver and solving once (17 starts x 2 problems, 24 LM iterations) (a first run compiles")
    assert start < err.index("compiling the branch solver and solving once (17 starts x 2 problems, 24 LM iterations): done in") < err.index("solved:")


def test_ik_json_and_out_files(tmp_path, capsys, rng):
    """``--json`` prints the documented record and ``--out`` writes the configurations with the JSON beside
    them; the numbers are those of the written configurations (recomputed here)."""
    out_path = tmp_path / "sub" / "q.npz"
    rc, out, err = run(capsys, "ik", "--batch", 3, "--seed", _seed(rng), "--solver", "native", "--ee", "LF_SHANK", "--ee", "RH_SHANK",
                       "--out", out_path, "--json", "--repeats", 1)
    assert rc == 0, err
    summary = json.loads(out)
    assert SUMMARY_KEYS <= set(summary)
    assert json.loads((tmp_path / "sub" / "q.json").read_text())["cost_total"] == summary["cost_total"]
    assert summary["solver"] == "native" and summary["end_effectors"] == ["LF_SHANK", "RH_SHANK"] and summary["batch"] == 3
    data = np.load(out_path)
    loaded = load_robot("quadruped.urdf")
    m = ik.ik_metrics(loaded.model, data["joint_q"], ["LF_SHANK", "RH_SHANK"], data["positions"], data["rotations"])
    assert data["joint_q"].shape == (3, 12)
    assert summary["position_error_median"] == pytest.approx(np.median(m["position_error"]), rel=1e-5, abs=1e-9)
    assert summary["success_rate"] == m["success_rate"] and summary["position_error_max"] < 1e-3


def test_ik_branch_options_reach_the_solver(capsys, rng):
    rc, out, err = run(capsys, "ik", "--batch", 2, "--seed", _seed(rng), "--order", "dense", "--schedule", "paths", "--json",
                       "--lock", "LF_HAA", "--repeats", 1)
    assert rc == 0, err
    s = json.loads(out)
    assert (s["plan"], s["schedule"], s["locked_joints"]) == ("dense", "paths", ["LF_HAA"])
    assert s["branch_compile"]["modules_compiled"] + s["branch_compile"]["modules_cached"] > 0
    assert s["position_error_max"] < 1e-3  # targets keep locked joints nominal: still reachable


@pytest.fixture
def no_launch(monkeypatch, capsys):
    """The quadruped model, loaded before the test; afterwards any kernel launch fails the test."""
    loaded = load_robot("quadruped.urdf")
    capsys.readouterr()  # Warp's lines of that load (the tests keep Warp's default log level) are not the test's
    monkeypatch.setattr(scenes, "load_robot", lambda *a, **k: loaded)

    def refuse(*a, **k):
        raise AssertionError("a kernel was launched")

    for name in ("launch", "launch_tiled", "capture_launch"):
        monkeypatch.setattr(wp, name, refuse)
    return loaded


def _nan_targets(tmp_path):
    pos = np.zeros((3, 1, 3), np.float32)
    pos[2, 0, 1] = np.nan
    np.savez(tmp_path / "nan.npz", positions=pos, links=np.array(["LF_SHANK"]))
    return tmp_path / "nan.npz"


@pytest.mark.parametrize(
    "args,message",
    [
        (["--ee", "no_such_link"], "end-effector link 'no_such_link': quadruped has no link of that name; its links"),
        (["--lock", "no_such_joint"], "locked joint 'no_such_joint' does not exist"),
        (["--batch", "0"], "--batch must be at least 1, got 0"),
        (["--targets", "NAN"], "positions of problems [2] are not finite"),
        (["--targets", "missing.npz"], "--targets 'missing.npz': no such file"),
        (["--solver", "fancy"], "unknown solver 'fancy'; available: branch, native"),
        (["--solver", "native", "--order", "tree"], "--order applies to --solver branch only"),
        (["/no/such/robot.urdf"], "robot file '/no/such/robot.urdf' does not exist"),
        (["g2"], "no robot named 'g2': the shipped robots are ur10, fr3, allegro, anymal, g1, g1_mjcf, g1_hands, g1_hands_mjcf, h1"),
    ],
)
def test_ik_bad_input_fails_before_any_launch(tmp_path, capsys, no_launch, args, message):
    out_path = tmp_path / "q.npz"
    args = [str(_nan_targets(tmp_path)) if a == "NAN" else a for a in args]
    rc, out, err = run(capsys, "ik", *args, "--out", out_path)
    assert rc == 2 and out == ""
    assert "newton-branch ik: error:" in err and message in err
    assert list(tmp_path.iterdir()) in ([], [tmp_path / "nan.npz"])
    if args[0] != "--lock":  # an argument error (the --ee links read from the robot's file): no "starting" banner before it
        assert "starting" not in err, err


def test_a_targets_file_that_is_not_npz_says_so(tmp_path, capsys, no_launch):
    """A ``.npz`` path holding something else: the error says what a targets file is (it used to be NumPy's
    ``allow_pickle`` message)."""
    (tmp_path / "bad.npz").write_text("not an archive")
    rc, out, err = run(capsys, "ik", "--targets", tmp_path / "bad.npz")
    assert rc == 2 and "is not a .npz archive (numpy.savez): give arrays 'positions' (n, E, 3)" in err
    assert "pickle" not in err and "starting" not in err


@pytest.mark.parametrize("device", ["cuda:7", "foo"])
@pytest.mark.parametrize("command", [("ik", "--batch", "4"), ("traj", "ur10", "--frames", "4"), ("run", "anymal_standing"),
                                     ("regress", "quadruped"), ("tune", "ur10", "--batch", "1")])
def test_a_device_this_machine_lacks_is_one_input_error_naming_the_devices(capsys, no_launch, command, device):
    """``--device`` is checked before any work: exit 2 and one line that names the option and the devices
    this machine has (it used to blame the robot file, or print Warp's bare message; regress exited 1)."""
    from newton_branch.runtime import devices

    rc, out, err = run(capsys, *command, "--device", device)
    lines = [line for line in err.splitlines() if not line.startswith("Warp CUDA")]  # Warp's own driver notice
    assert (rc, out, len(lines)) == (2, "", 1), (rc, out, err)
    assert lines[0].startswith(f"newton-branch {command[0]}: error: --device '{device}': no such Warp device on this machine; "
                               f"available: {', '.join(devices.available())}"), lines
    assert "robot file" not in err


def test_load_robot_checks_its_device_first():
    from newton_branch.apps.robots import load_robot

    with pytest.raises(ValueError, match=r"^device 'cuda:7': no such Warp device on this machine; available: cpu"):
        load_robot("ur10", device="cuda:7")


@pytest.mark.parametrize(
    "text,message",
    [
        ('robot = "quadruped.urdf"\nbacth = 2\n', "unknown key 'bacth'"),
        ('robot = "quadruped.urdf"\nsolver = "fancy"\n', "unknown solver 'fancy'; available: branch, native"),
        ('robot = "quadruped.urdf"\nlocked_joints = ["nope"]\n', "locked joint 'nope' does not exist"),
    ],
)
def test_run_bad_scene_fails_before_any_launch(tmp_path, capsys, no_launch, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    rc, out, err = run(capsys, "run", path, "--out", tmp_path / "out")
    assert rc == 2 and out == "" and message in err and str(path) in err
    assert not (tmp_path / "out").exists()


def test_no_launch_guard_catches_a_solve(no_launch):
    """The guard of the tests above is live: good input reaches a kernel launch and trips it."""
    with pytest.raises(AssertionError, match="a kernel was launched"):
        main(["ik", "--batch", "1"])


def test_every_subcommand_under_one_script():
    sub = next(a for a in cli._parser()._actions if a.dest == "command")
    assert {"plan", "ik", "run", "regress"} <= set(sub.choices)
