"""The ``newton-branch traj`` command (trajectory IK, paper Sec. IV-b): summary, JSON, files and plot,
branch against native on the same task, and bad input failing before any solver exists."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from test_scenes import run

from newton_branch.adapters.ik import forward_kinematics
from newton_branch.apps import trajectories
from newton_branch.apps.scene_common import resolve_robot

TRAJ_KEYS = {"robot", "dofs", "frames", "problems", "dt", "waypoints", "seed", "scale", "end_effectors", "iterations", "solver",
             "device", "device_name", "kb", "block_width", "weights", "position_error", "rotation_error",
             "position_error_per_frame_max", "joint_velocity_rms", "joint_velocity_max", "joint_acceleration_rms",
             "limit_violation_max", "cost_mean", "costs", "time_per_solve_s", "timing", "construct_seconds",
             "first_call_seconds", "warp_modules_compiled", "kernel_cache", "versions", "date"}


def _seed(rng) -> int:
    return int(rng.integers(1 << 30))


def test_traj_prints_the_summary_and_writes_its_files(tmp_path, capsys, rng):
    """A UR10 trajectory task: the summary on stdout, progress on stderr, ``--out`` writes the trajectories
    and targets with the JSON beside them (its numbers recomputed here from the written trajectories), and
    ``--plot`` a PNG."""
    out_path, png = tmp_path / "t.npz", tmp_path / "t.png"
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 12, "--problems", 2, "--seed", _seed(rng), "--out", out_path, "--plot", png)
    assert rc == 0, err
    for label in ("2 x 12 frames at 30 Hz", "position error [mm]", "rotation error [mrad]", "smoothness", "joint-limit violation",
                  "time per solve", "cyclic frames, fused schedule", "superblocks of 2 frames, width 12"):
        assert label in out, label
    assert "first solve (32 LM iterations) (a first run compiles its kernels: up to minutes) ..." in err and "solved:" in err
    assert err.index("building the branch trajectory solver: done in") < err.index("first solve (32 LM iterations): done in")
    assert "2 trajectories x 12 frames" in err and "tracking                  " in out
    s = json.loads(out_path.with_suffix(".json").read_text())
    assert s["kernel_cache"] == ("warm" if s["warp_modules_compiled"] == 0 else "cold")
    assert TRAJ_KEYS <= set(s) and s["solver"] == "branch" and s["time"] == "cyclic" and s["kb"] == 2
    data = np.load(out_path)
    q, targets = data["joint_q"], data["target_positions"]
    assert q.shape == (2, 12, 6) and targets.shape == (2, 12, 1, 3)
    from newton_branch.apps.robots import load_robot

    model = load_robot("ur10").model
    ee = model.body_count - 1
    err_m = np.linalg.norm(forward_kinematics(model, q.reshape(24, 6))[:, ee, :3] - targets.reshape(24, 3), axis=-1)
    assert s["position_error"]["max"] == pytest.approx(err_m.max(), rel=1e-4, abs=1e-7)
    assert np.array_equal(q[:, 0], data["target_q"][:, 0]), "frame 0 is fixed at the first waypoint"
    assert png.stat().st_size > 10_000


def test_traj_says_whether_its_kernels_came_from_the_cache(capsys, rng):
    """The same task twice: the second run compiles nothing, and the summary says every module came from
    Warp's kernel cache (it used to say "compiles cold" every time)."""
    args = ("traj", "ur10", "--frames", 6, "--problems", 1, "--seed", _seed(rng), "--iterations", 4)
    assert run(capsys, *args)[0] == 0
    rc, out, err = run(capsys, *args, "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert (s["warp_modules_compiled"], s["kernel_cache"]) == (0, "warm")
    rc, out, err = run(capsys, *args)
    line = next(x for x in out.splitlines() if x.startswith("first solve"))
    warm = r"(every module from Warp's kernel cache|0 of \d+ Warp modules? compiled, the others read from Warp's kernel cache)"
    assert re.search(f"; {warm}$", line) and "cold" not in line, line  # "0 of N": N modules newly loaded by this process
    assert re.search(rf"first solve \(4 LM iterations\): done in [\d.]+ s \({warm}\)", err), err


def test_traj_plot_without_matplotlib_fails_before_any_work(capsys, monkeypatch):
    """``--plot`` on an install without matplotlib: one error line and exit 2 before anything is loaded
    (it used to solve, write, then end in an ImportError traceback)."""
    import sys

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib fails as on a default install
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 6, "--plot", "x.png")
    assert rc == 2 and out == "", (rc, out, err)
    lines = [x for x in err.splitlines() if "CUDA" not in x]
    assert lines == ['newton-branch traj: error: --plot needs matplotlib, which is not installed: pip install matplotlib '
                     '(in a checkout: pip install -e ".[bench]")'], lines


def test_the_plot_labels_each_joint_curve(tmp_path, monkeypatch):
    """The plot's joint curves carry a legend of the joints' names (the label's last part)."""
    from newton_branch.apps.robots import load_robot

    assert trajectories.joint_labels(load_robot("ur10"), range(6)) == [
        "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
    import matplotlib.figure

    legends = []
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, *a, **k):
        legends.extend([t.get_text() for t in ax.get_legend().get_texts()] for ax in fig.axes)
        return original(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    task = trajectories.TrajectoryTask(robot=resolve_robot("ur10"), frames=4, problems=1, iterations=2)
    trajectories.plot(trajectories.solve(trajectories.prepare(task, "cpu")), tmp_path / "p.png")
    assert legends[0][:2] == ["shoulder_pan_joint", "shoulder_lift_joint"] and len(legends[0]) == 6
    assert legends[1] == ["wrist_3_link"]


def test_tracking_note_gives_a_verdict():
    """The summary's tracking line: within 1 mm, or the smoothness penalties' price with what to change."""
    s = {"position_error": {"median": 8e-3}, "position_error_per_frame_max": [0.0, 0.01, 0.05, 0.02],
         "weights": dict(trajectories.DEFAULT_WEIGHTS)}
    note = trajectories.tracking_note(s)
    assert note.startswith("expected: the targets are reachable") and "velocity weight 0.05" in note and "frame 2" in note
    assert "--velocity-weight" in note
    s["position_error"]["median"] = 2e-4
    assert trajectories.tracking_note(s).startswith("tracks the reachable targets within 1 mm")


@pytest.mark.slow
def test_branch_and_native_reach_the_same_costs(rng):
    """The same FR3 task (acceleration smoothness, 2 problems x 20 frames) solved by both registry solvers:
    per-trajectory costs within 0.2% (the matched-accuracy gate's cost criterion)."""
    seed = _seed(rng)
    costs = {}
    for solver in ("native", "branch"):
        task = trajectories.TrajectoryTask(robot=resolve_robot("fr3"), frames=20, problems=2, seed=seed, solver=solver)
        result = trajectories.solve(trajectories.prepare(task, "cpu"))
        costs[solver] = result.costs
    np.testing.assert_allclose(costs["branch"], costs["native"], rtol=2e-3)


@pytest.mark.parametrize(("args", "message"), [
    (("--frames", 1), "--frames must be at least 2"),
    (("--frames", 8, "--problems", 0), "--problems must be at least 1"),
    (("--frames", 8, "--waypoints", 9), "--waypoints must be in 2 .. frames (8)"),
    (("--frames", 8, "--solver", "native", "--time", "chrono"), "--time applies to --solver branch only"),
    (("--frames", 8, "--out", "x.txt"), "--out 'x.txt': give a .npz path"),
    (("--frames", 8, "--ee", "no_such_link"), "end-effector link 'no_such_link'"),
    (("--frames", 8, "--solver", "nope"), "unknown trajectory solver 'nope'"),
])
def test_traj_bad_input_is_an_error_before_any_solve(capsys, args, message):
    rc, out, err = run(capsys, "traj", "ur10", *args)
    assert rc == 2 and message in err and "first solve" not in err, err


def test_run_a_trajectory_scene_writes_its_files(tmp_path, capsys):
    """``run`` on a scene with ``frames``: the trajectory task, its summary and files."""
    scene = tmp_path / "arm.toml"
    scene.write_text('robot = "ur10"\nframes = 10\nbatch = 2\n[targets]\nseed = 3\n[solver_options]\ntime = "chrono"\nschedule = "serial"\n')
    rc, out, err = run(capsys, "run", scene, "--out", tmp_path / "out")
    assert rc == 0, err
    assert "2 x 10 frames at 30 Hz" in out and "chrono frames, serial schedule" in out
    s = json.loads((tmp_path / "out" / "arm.json").read_text())
    assert s["frames"] == 10 and s["problems"] == 2 and s["iterations"] == 32
    assert np.load(tmp_path / "out" / "arm.npz")["joint_q"].shape == (2, 10, 6)


@pytest.mark.parametrize(("text", "message"), [
    ('frames = 1\n', "frames must be an integer >= 2, got 1"),
    ('frames = 8\nstarts = 4\n', "starts is single-frame only"),
    ('frames = 8\nlocked_joints = ["shoulder_pan_joint"]\n', "locked_joints is single-frame only"),
    ('frames = 8\nwaypoints = 9\n', "waypoints must be an integer in 2 .. frames (8)"),
    ('frames = 8\n[solver_options]\norder = "tree"\n', "solver_options.order is not an option of trajectory solver 'branch'"),
    ('frames = 8\n[solver_options]\ntime = "sideways"\n', "solver_options.time = 'sideways'; choose one of chrono, cyclic, auto"),
    ('frames = 8\nsolver = "nope"\n', "unknown trajectory solver 'nope'"),
])
def test_bad_trajectory_scenes_name_the_key(tmp_path, text, message):
    from newton_branch.apps.scene_common import SceneError
    from newton_branch.apps.scene_files import load_scene

    path = tmp_path / "bad.toml"
    path.write_text('robot = "ur10"\n' + text)
    with pytest.raises(SceneError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        load_scene(path)


def test_tune_frames_then_traj_uses_the_cached_winner(tmp_path, capsys):
    """``tune ur10 --batch 2 --frames 6`` times the trajectory candidates against native and records the
    winner; ``traj`` with ``auto`` then runs it and says so; another horizon falls back to the rule."""
    cache = tmp_path / "tuning.json"
    rc, out, err = run(capsys, "tune", "ur10", "--batch", 2, "--frames", 6, "--device", "cpu", "--cache", cache,
                       "--candidates", "chrono/serial", "cyclic/fused", "--json")
    assert rc == 0, err
    record = json.loads(out)
    (cell,) = record["cells"]
    assert cell["batch"] == 2 and cell["frames"] == 6 and {c["configuration"] for c in cell["candidates"]} == {"chrono/serial", "cyclic/fused"}
    assert all(c["gate_passed"] for c in cell["candidates"]), cell
    assert cell["winner"] == min(cell["candidates"], key=lambda c: c["ms"])["configuration"] and cache.exists()
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 6, "--problems", 2, "--device", "cpu", "--tuning-cache", cache, "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert s["configuration"]["source"] == "tuned" and s["configuration"]["configuration"] == cell["winner"]
    assert f"{s['time']}/{s['schedule']}" == cell["winner"]
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 7, "--problems", 2, "--device", "cpu", "--tuning-cache", cache, "--json")
    assert rc == 0 and json.loads(out)["configuration"]["source"] == "rule", err
