"""Issue 40's trajectory terms in ``newton-branch traj`` and trajectory scenes: ``--jerk``, ``--velocity-limit``
(a weight; limits ``--max-velocity`` or the robot file's), ``--anchor``, ``--gravity-torque`` and the scene's
``[objectives]``; the summary says how far the result is from each velocity limit, the plot shows joint
velocity against its limit; bad input fails before any solve, naming the objective and the field."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from test_scenes import run

from newton_branch.apps import trajectories
from newton_branch.apps.scene_common import SceneError, resolve_robot
from newton_branch.apps.scene_files import load_scene

TERMS = ("--jerk", "1e-6", "--velocity-limit", "10", "--max-velocity", "1.0", "--anchor", "4", "--gravity-torque", "1e-3")


def test_traj_with_every_term_reports_each_limit(tmp_path, capsys, monkeypatch, rng):
    """UR10, 8 frames, every new term on (limits 1 rad/s): superblocks of 3 frames; stdout has a line per
    joint with its limit, its largest |v| and the ratio, which the JSON repeats and the written trajectory
    recomputes; the plot's middle panel is joint velocity over its limit."""
    import matplotlib.figure

    labels = []
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, *a, **k):
        labels.extend(ax.get_ylabel() for ax in fig.axes)
        return original(fig, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    out_path, png = tmp_path / "t.npz", tmp_path / "t.png"
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 8, "--seed", int(rng.integers(1 << 30)), *TERMS, "--out", out_path, "--plot", png)
    assert rc == 0, err
    s = json.loads(out_path.with_suffix(".json").read_text())
    assert s["kb"] == 3 and s["anchors"] == [4] and s["weights"]["velocity_limit"] == 10.0 and s["weights"]["jerk"] == 1e-6
    q = np.load(out_path)["joint_q"][0].astype(np.float64)
    peak = np.abs(np.diff(q, axis=0)).max(axis=0) * 30.0
    assert [r["joint"] for r in s["velocity_limits"]] == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                                          "wrist_2_joint", "wrist_3_joint"]
    for r, m in zip(s["velocity_limits"], peak):
        assert r["limit"] == 1.0 and r["max"] == pytest.approx(m, rel=1e-4, abs=1e-6) and r["ratio"] == pytest.approx(m, rel=1e-4, abs=1e-6)
        assert f"{r['joint']:<22}{1.0:>8.3g}{r['max']:>10.4g}{r['ratio']:>11.4f}" in out, r["joint"]
    assert s["velocity_limit_ratio_max"] == pytest.approx(peak.max(), rel=1e-4)
    assert "velocity limits" in out and "hinge weight 10" in out and ("every joint within its limit" in out or "over by up to" in out)
    assert "jerk                      rms" in out and "anchors                   max" in out and "gravity torque            rms" in out
    assert s["gravity_torque"]["max"] > 1.0 and s["anchor_error_max"] >= 0.0
    assert labels == ["joint coordinate [rad or m]", "joint velocity / its limit", "position error [mm]"]


def test_tracking_note_says_when_a_velocity_limit_binds():
    s = {"position_error": {"median": 8e-3}, "position_error_per_frame_max": [0.0, 0.01, 0.05], "velocity_limit_ratio_max": 1.0001,
         "weights": {**trajectories.DEFAULT_WEIGHTS, "velocity_limit": 10.0}}
    assert trajectories.tracking_note(s).startswith("a velocity limit binds (max |v| at 100.0% of its limit)")
    s["velocity_limit_ratio_max"] = 0.5
    assert trajectories.tracking_note(s).startswith("expected: the targets are reachable")


def test_traj_without_the_terms_keeps_its_summary(capsys):
    """No new term: no limit table or term lines, superblocks of 2 frames (the defaults are unchanged); the robot
    file's limits are reported in the JSON all the same."""
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 6, "--iterations", 4, "--json")
    assert rc == 0, err
    s = json.loads(out)
    assert s["kb"] == 2 and s["weights"]["velocity_limit"] == 0.0 and "gravity_torque" not in s and s["anchors"] == []
    assert len(s["velocity_limits"]) == 6  # the robot file's limits are reported, not enforced
    assert trajectories.objective_lines(s) == []


@pytest.mark.parametrize(("args", "message"), [
    (("--anchor", 0), "IKObjectiveFrameAnchor: frames: frame 0 is fixed (the first waypoint); anchor frames 1 .. 7"),
    (("--anchor", 8), "IKObjectiveFrameAnchor: frames: frame 8 is out of range; the trajectory has frames 0 .. 7"),
    (("--anchor", 3, "--anchor", 3), "IKObjectiveFrameAnchor: frames [3, 3] repeats a frame"),
    (("--velocity-limit", -1), "weight 'velocity_limit' must be finite and >= 0, got -1.0"),
    (("--jerk", "nan"), "weight 'jerk' must be finite and >= 0"),
    (("--velocity-limit", 10, "--max-velocity", 0), "IKObjectiveVelocityLimit: limits must be positive velocities [rad/s or m/s], got (0.0,)"),
    (("--max-velocity", "fast"), "--max-velocity 'fast': give one velocity or comma-separated velocities"),
    (("--velocity-limit", 10, "--max-velocity", "1,2"), "IKObjectiveVelocityLimit: limits has 2 entries; give one number or one per dof (6"),
])
def test_traj_bad_terms_fail_before_any_solve(capsys, args, message):
    rc, out, err = run(capsys, "traj", "ur10", "--frames", 8, *args)
    assert rc == 2 and message in err and "first solve" not in err, err


def test_a_trajectory_scene_takes_the_terms(tmp_path, capsys):
    """``[objectives]``: weights of the task's terms, ``anchors`` and ``velocity_limits``; ``run`` solves them."""
    scene = tmp_path / "arm.toml"
    scene.write_text('robot = "ur10"\nframes = 8\nbatch = 1\niterations = 8\n[objectives]\njerk = 1e-6\nvelocity_limit = 10\n'
                     'velocity_limits = [1.0, 1.0, 1.5, 2.0, 2.0, 2.0]\nanchors = [3, 5]\nanchor = 0.5\ngravity_torque = 1e-3\n')
    parsed = load_scene(scene)
    assert parsed.objectives == {"jerk": 1e-6, "velocity_limit": 10.0, "velocity_limits": (1.0, 1.0, 1.5, 2.0, 2.0, 2.0), "anchors": (3, 5),
                                 "anchor": 0.5, "gravity_torque": 1e-3}
    task = trajectories.from_scene(parsed)
    assert task.anchors == (3, 5) and task.velocity_limits == (1.0, 1.0, 1.5, 2.0, 2.0, 2.0) and task.weight("anchor") == 0.5
    rc, out, err = run(capsys, "run", scene, "--out", tmp_path / "out")
    assert rc == 0, err
    s = json.loads((tmp_path / "out" / "arm.json").read_text())
    assert s["kb"] == 3 and [r["limit"] for r in s["velocity_limits"]] == [1.0, 1.0, 1.5, 2.0, 2.0, 2.0] and s["anchors"] == [3, 5]
    assert "velocity limits" in out


def test_the_shipped_fr3_trajectory_scene_sets_a_velocity_limit():
    scene = load_scene("fr3_trajectory")
    assert scene.objectives == {"velocity_limit": 10.0}
    assert trajectories.from_scene(scene).weight("velocity_limit") == 10.0


@pytest.mark.parametrize(("text", "message"), [
    ('frames = 8\n[objectives]\njerks = 1.0\n', "unknown key objectives.'jerks' (did you mean 'jerk'?)"),
    ('frames = 8\n[objectives]\nanchors = [0]\n', "objectives: IKObjectiveFrameAnchor: frames: frame 0 is fixed"),
    ('frames = 8\n[objectives]\nanchors = [2.5]\n', "objectives.anchors must hold frame indices (ints)"),
    ('frames = 8\n[objectives]\nvelocity_limits = -1\n', "objectives: IKObjectiveVelocityLimit: limits must be positive"),
    ('frames = 8\n[objectives]\nvelocity_limits = ["a"]\n', "objectives.velocity_limits must hold numbers only"),
    ('frames = 8\n[objectives]\ngravity_torque = -1\n', "objectives: weight 'gravity_torque' must be finite and >= 0"),
    ('[objectives]\njerk = 1.0\n', "[objectives] is for trajectory scenes (frames = T)"),
])
def test_bad_objective_tables_name_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text('robot = "ur10"\n' + text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert message in str(info.value), str(info.value)


def test_branch_and_native_solve_a_binding_system_alike(rng):
    """FR3, 2 problems x 12 frames linearized on the waypoint path, jerk, a binding velocity limit (0.5 rad/s), an
    anchor and gravity torques: the registry's branch and native solvers assemble the same superblocks
    (``kb = 3``) and each step passes the linear-solve gate against the float64 band solve. (Their later
    iterates part by rounding, which a binding hinge amplifies, since a dof at its limit may flip in or out of
    the Gauss-Newton model: after 32 iterations two correct solvers' costs may differ by percents.)"""
    import warp as wp
    from test_trajectory import linearize

    from newton_branch.adapters import trajectory as tj

    task = trajectories.TrajectoryTask(robot=resolve_robot("fr3"), frames=12, problems=2, seed=int(rng.integers(1 << 30)), anchors=(6,),
                                       velocity_limits=0.5, weights={"jerk": 1e-6, "velocity_limit": 10.0, "gravity_torque": 1e-3})
    systems = {}
    for solver in ("native", "branch"):
        prep = trajectories.prepare(dataclasses.replace(task, solver=solver), "cpu")
        opt, _, _ = trajectories.build(prep)
        assert opt.kb == 3
        linearize(opt, wp.array(prep.target_q, dtype=wp.float32, device=opt.device))  # the path is faster than the limits
        (k,) = [k for k, o in enumerate(opt.temporal_objectives) if isinstance(o, tj.IKObjectiveVelocityLimit)]
        assert np.count_nonzero(opt.temporal_slope.numpy()[:, k]) > 0, "the hinge binds"
        opt.x_bar.fill_(float("nan"))
        opt._solve_banded()
        systems[solver] = [a.numpy() for a in (opt.d_bar, opt.l_bar, opt.b_bar, opt.x_bar)]
        verdict = tj.gate.linear_solve_gate(*systems[solver])
        assert verdict["passed"], (solver, verdict)
    for a, b in zip(systems["native"][:3], systems["branch"][:3]):
        assert np.array_equal(a, b), "the same assembly"
