"""Scene configs (newton_branch/apps/scene_files.py), their runner (apps/scenes.py) and the ``newton-branch run`` / ``regress`` commands."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import PAPER_ROBOTS, ROOT

from newton_branch import registry
from newton_branch.adapters import ik
from newton_branch.apps import scene_files, scenes
from newton_branch.apps.cli import main
from newton_branch.apps.robots import load_robot
from newton_branch.apps.scene_common import GateRow, SceneError
from newton_branch.apps.scene_gate import format_table

SCENES = sorted((ROOT / "scenes").glob("*.toml"))
SUMMARY_KEYS = {
    "scene", "robot", "dofs", "end_effectors", "seed", "scale", "batch", "starts", "iterations", "solver", "plan", "schedule", "device",
    "device_name", "position_error_median", "position_error_p95", "position_error_max", "rotation_error_median",
    "rotation_error_p95", "rotation_error_max", "position_rms", "rotation_rms", "limit_violation_max", "success_rate",
    "cost_total", "time_per_solve_s", "solve_times_s", "timing", "compile_seconds", "first_solve_seconds", "modules_compiled",
    "kernel_cache", "branch_compile", "plan_report", "versions", "date",
}


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out = capsys.readouterr()
    return rc, out.out, out.err


def _scene(tmp_path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


QUADRUPED = 'robot = "quadruped.urdf"\nbatch = 2\n'


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_every_shipped_scene_parses_and_fits_its_robot(path):
    """Every scene parses, names a solver of the registry, and its links and locked joints exist on its
    robot (prepare builds the targets: finite, one row per problem)."""
    scene = scene_files.load_scene(path)
    if scene.kind == "contact":  # a SolverSteel scene: its worlds build, the solvers of both names construct
        from newton_branch.apps import contact

        assert scene.solver in registry.available("contact") and scene.batch <= 4
        w = contact.build(scene, "cpu")
        assert w.worlds == scene.batch and w.model.articulation_count == scene.batch * (1 + scene.boxes)
        assert contact.make_solver(scene, w, "branch").replaced
        return
    if scene.frames is not None:  # a trajectory scene: the waypoint task's targets, one row per (problem, frame)
        from newton_branch.apps import trajectories

        assert scene.solver in registry.available("trajectory") and scene.batch * scene.frames <= 256
        prep = trajectories.prepare(trajectories.from_scene(scene), "cpu")
        rows = scene.batch * scene.frames
        assert prep.positions.shape == (rows, len(prep.links), 3) and np.all(np.isfinite(prep.positions))
        return
    assert scene.solver in registry.available("ik") and scene.batch <= 16  # small enough for regress on a CPU
    prep = scenes.prepare(scene, "cpu")
    assert prep.positions.shape == (scene.batch, len(prep.links), 3) and np.all(np.isfinite(prep.positions))
    assert prep.rotations is None or prep.rotations.shape == (scene.batch, len(prep.links), 4)


def test_shipped_scenes_cover_every_paper_robot_by_name():
    """A scene per robot of the paper, each naming its robot by its shipped name; plus the bundled quadruped."""
    from newton_branch import assets

    named = {scene_files.load_scene(p).robot for p in SCENES}
    assert {assets.robot(name) for name in PAPER_ROBOTS} <= named
    assert any(r.endswith("quadruped.urdf") for r in named)
    for p in SCENES:
        robot = next(line for line in p.read_text().splitlines() if line.startswith("robot"))
        assert robot.split("=")[1].split("#")[0].strip().strip('"') in (*assets.names(), "quadruped.urdf"), p.name
    assert (ROOT / "scenes") == scene_files.shipped_scenes_dir()  # the checkout's scenes are the installed ones


CONTACT = 'kind = "contact"\nrobot = "quadruped.urdf"\n'


@pytest.mark.parametrize(
    "text,message",
    [
        (CONTACT + "batch = 0\n", "batch must be an integer >= 1, got 0"),
        (CONTACT + "substepz = 3\n", "unknown key 'substepz' (did you mean 'substeps'?)"),
        (CONTACT + 'solver = "mujoco"\n', "solver 'mujoco' is not a contact solver; available: branch, native"),
        (CONTACT + '[solver_options]\norder = "banded"\n', "order 'banded'; choose one of tree, dense"),
        (CONTACT + '[solver_options]\norder = "auto"\nschedule = "warp"\n', "schedule 'warp'; choose one of"),
        (CONTACT + '[solver_options]\norder = "banded"\nschedule = "auto"\n', "order 'banded'; choose one of tree, dense"),
        (CONTACT + 'solver = "native"\n[solver_options]\norder = "dense"\n', "solver_options.order is not an option of contact solver 'native'"),
        (CONTACT + "[steel_options]\niterationz = 3\n", "steel_options.iterationz is not a SolverSteel keyword"),
        (CONTACT + "dt = 0\n", "dt must be a finite number > 0"),
        ('kind = "wrench"\nrobot = "quadruped.urdf"\n', "kind = 'wrench'; give 'ik'"),
    ],
)
def test_contact_scene_errors_name_the_key(tmp_path, text, message):
    with pytest.raises(SceneError, match=re.escape(message)):
        scene_files.load_scene(_scene(tmp_path, text))


def test_a_contact_scene_may_leave_its_configuration_to_auto(tmp_path):
    scene = scene_files.load_scene(_scene(tmp_path, CONTACT + '[solver_options]\norder = "auto"\nschedule = "auto"\nspecialize = true\n'))
    assert scene.options("branch") == {"order": "auto", "schedule": "auto", "specialize": True}


@pytest.mark.slow
def test_run_a_contact_scene_writes_its_trajectory_and_summary(capsys, tmp_path):
    rc, out, err = run(capsys, "run", "quadruped_contact", "--out", tmp_path, "--json")
    assert rc == 0, err
    for step in ("quadruped_contact: building 2 worlds of quadruped.urdf with 1 box each", "quadruped_contact: building the branch contact solver",
                 "  substep 1/5 (collision and solver, first launch)"):  # the long steps say so, before and after
        assert err.index(f"{step} (a first run compiles its kernels: up to minutes) ...") < err.index(f"{step}: done in"), step
    s = json.loads(out)
    assert s["kind"] == "contact" and s["worlds"] == 2 and s["branch"]["replaced"][0]["size"] == 18
    assert s["branch"]["native"] == [{"size": 6, "reason": "free rigid bodies (Steel's own 6x6 inverse)"}]
    assert len(s["impulse_max"]) == 5 and max(s["impulse_max"]) > 0
    saved = np.load(tmp_path / "quadruped_contact.npz")
    assert saved["joint_qd"].shape[0] == 5 and np.all(np.isfinite(saved["joint_qd"]))
    assert json.loads((tmp_path / "quadruped_contact.json").read_text())["scene"] == "quadruped_contact"


@pytest.mark.parametrize(
    "text,message",
    [
        (QUADRUPED + "bach = 4\n", "unknown key 'bach' (did you mean 'batch'?)"),
        (QUADRUPED + "[targets]\nsead = 1\n", "unknown key targets.'sead'"),
        (QUADRUPED + "[posture]\nweight = 1.0\nrest_pose = 'nominal'\n", "unknown key posture.'rest_pose'"),
        (QUADRUPED + 'solver = "fancy"\n', "unknown solver 'fancy'; available: branch, native"),
        (QUADRUPED + '[solver_options]\norder = "tree"\nschedul = "levels"\n', "solver_options.schedul is not an option of solver 'branch'"),
        (QUADRUPED + '[solver_options]\nschedule = "tiled"\n', "solver_options.schedule = 'tiled'; choose one of serial, levels, paths, instance_blocks, cooperative, fused"),
        ('robot = "quadruped.urdf"\nbatch = "8"\n', "batch must be int, got str '8'"),
        ('robot = "quadruped.urdf"\nbatch = 0\n', "batch must be an integer >= 1, got 0"),
        (QUADRUPED + "floating = 1\n", "floating must be bool, got int 1"),
        (QUADRUPED + 'end_effectors = ["a", 3]\n', "end_effectors[1] must be str, got 3"),
        (QUADRUPED + "[targets]\nscale = -1.0\n", "targets.scale must be a finite number >= 0"),
        (QUADRUPED + '[targets]\nsource = "missing.npz"\n', "targets.source 'missing.npz': no such file"),
        ("batch = 2\n", "robot is required"),
        ('robot = "no/such/robot.urdf"\n', "robot file 'no/such/robot.urdf' does not exist"),
        (QUADRUPED + "batch = 3\n", "not valid TOML"),
    ],
)
def test_scene_errors_name_the_file_and_key(tmp_path, text, message):
    path = _scene(tmp_path, text)
    with pytest.raises(SceneError) as err:
        scene_files.load_scene(path)
    assert str(path) in str(err.value) and message in str(err.value)


def test_robot_lookup_scene_folder_then_shipped_names(tmp_path):
    """A robot is a file beside the scene first, then a shipped robot's name (with its defaults: free root,
    end-effectors), then a Newton bundled asset; an unknown name lists the shipped ones, a missing path
    says where it looked; both before any model exists."""
    import newton.examples

    from newton_branch import assets

    quad = Path(newton.examples.get_asset("quadruped.urdf"))
    (tmp_path / "scenes").mkdir()
    path = _scene(tmp_path / "scenes", 'robot = "g1"\n')
    scene = scene_files.load_scene(path)
    assert scene.robot == assets.robot("g1") and scene.floating and scene.end_effectors == assets.entry("g1").end_effectors
    assert not scene_files.load_scene(_scene(tmp_path / "scenes", 'robot = "g1"\nfloating = false\n', "f.toml")).floating
    shutil.copy(quad, tmp_path / "scenes" / "g1")  # a file of that name beside the scene wins
    assert scene_files.load_scene(path).robot == str(tmp_path / "scenes" / "g1")
    bundled = _scene(tmp_path, 'robot = "quadruped.urdf"\n', "b.toml")
    assert scene_files.load_scene(bundled).robot == str(quad)
    with pytest.raises(SceneError, match="no robot named 'g2': the shipped robots are ur10, fr3, allegro"):
        scene_files.load_scene(_scene(tmp_path, 'robot = "g2"\n', "u.toml"))
    with pytest.raises(SceneError, match="robot file 'robots/quad.urdf' does not exist"):
        scene_files.load_scene(_scene(tmp_path, 'robot = "robots/quad.urdf"\n', "m.toml"))


def test_shipped_scenes_run_by_name(tmp_path, capsys):
    rc, out, err = run(capsys, "run", "quadruped", "--out", tmp_path, "--batch", 2, "--repeats", 1)
    assert rc == 0, err
    assert (tmp_path / "quadruped.json").is_file()
    rc, out, err = run(capsys, "run", "no_such_scene")
    assert rc == 2 and "no shipped scene of that name (shipped: allegro, anymal, anymal_propagation, anymal_standing, fr3, fr3_cubes, fr3_trajectory, g1" in err


def test_run_writes_npz_and_json(tmp_path, capsys, rng):
    """``run`` writes the configurations and the documented metrics; the JSON numbers are those of the
    written configurations, and reachable targets are reached."""
    seed = int(rng.integers(1 << 30))
    path = _scene(tmp_path, QUADRUPED + f'name = "quad"\n[targets]\nseed = {seed}\nscale = 0.3\n'
                                        '[solver_options]\norder = "tree"\nschedule = "serial"\n')
    rc, out, err = run(capsys, "run", path, "--out", tmp_path / "out", "--batch", 3, "--repeats", 1)
    assert rc == 0, err
    assert "position error [mm]" in out and "compil" in err
    summary = json.loads((tmp_path / "out" / "quad.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["solver"] == "branch" and summary["plan"] == "tree" and summary["schedule"] == "serial"
    assert summary["batch"] == 3 and summary["device"] == "cpu" and summary["scene_file"] == str(path)
    assert set(summary["versions"]) >= {"newton-branch", "newton", "warp-lang"}
    data = np.load(tmp_path / "out" / "quad.npz")
    assert data["joint_q"].shape == (3, 12) and data["position_error"].shape == (3, 4) and data["rotation_error"].shape == (3, 4)
    loaded = load_robot("quadruped.urdf")
    m = ik.ik_metrics(loaded.model, data["joint_q"], list(data["links"]), data["positions"], data["rotations"])
    assert summary["position_error_max"] == pytest.approx(m["position_max"], rel=1e-5, abs=1e-9)
    assert summary["rotation_error_p95"] == pytest.approx(np.percentile(m["rotation_error"], 95), rel=1e-5, abs=1e-9)
    assert summary["position_error_max"] < 1e-3 and summary["success_rate"] == 1.0


def test_run_targets_file(tmp_path, capsys, rng):
    """Targets from a .npz (path relative to the scene): the first ``batch`` rows are solved, with the file's links."""
    loaded = load_robot("quadruped.urdf")
    links = ["LF_SHANK", "RH_SHANK"]
    q = scenes.perturbed_pose(loaded, rng, 4, 0.3)
    pose = ik.forward_kinematics(loaded.model, q)[:, [loaded.articulation.body_index(n) for n in links]]
    np.savez(tmp_path / "poses.npz", positions=pose[..., :3], rotations=pose[..., 3:], links=np.array(links))
    path = _scene(tmp_path, 'robot = "quadruped.urdf"\nbatch = 3\nsolver = "native"\n[targets]\nsource = "poses.npz"\n')
    rc, out, err = run(capsys, "run", path, "--out", tmp_path / "out", "--json", "--repeats", 1)
    assert rc == 0, err
    summary = json.loads(out)
    assert summary["targets"] == str(tmp_path / "poses.npz") and summary["end_effectors"] == links and summary["batch"] == 3
    assert summary["solver"] == "native" and summary["plan"] is None
    np.testing.assert_allclose(np.load(tmp_path / "out" / "s.npz")["positions"], pose[:3, :, :3], atol=1e-6)
    assert summary["position_error_max"] < 1e-3


def test_regress_table_gives_contact_scenes_their_own_columns():
    """Contact rows have no position errors or costs: they get a table of their own (worlds, substeps, the most
    rows per world, branch's worst difference from native, the sizes replaced), not a row of dashes."""
    ik_row = GateRow("ur10", True, "ok", *({"batch": 2, "position_error_max": 1e-4, "rotation_error_max": 2e-4,
                                                   "success_rate": 1.0, "cost_total": 0.5},) * 2)
    contact_row = {"batch": 2, "substeps": 5, "rows_max": 42, "position_error_max": None}
    rows = [ik_row, GateRow("quadruped_contact", True, "5 substeps within", {**contact_row, "replaced": [18], "worst": 1.4e-6},
                                   contact_row, kind="contact"),
            GateRow("g1_standing", False, "substep 2: Y differs", {**contact_row, "replaced": [], "worst": 3e-3}, contact_row,
                           kind="contact"),
            GateRow("fr3_cubes", False, "robot file broke", kind="contact")]
    text = format_table(rows)
    ik_part, contact_part = text.split("\n\n")
    assert ik_part.splitlines()[0].startswith("scene") and "ur10" in ik_part and "quadruped_contact" not in ik_part
    head, _, *lines = contact_part.splitlines()
    assert head.split() == ["contact", "scene", "worlds", "substeps", "rows", "max", "worst", "diff", "branch", "replaced", "gate"]
    assert lines[0].split() == ["quadruped_contact", "2", "5", "42", "1.4e-06", "18", "dofs", "pass"]
    assert lines[1].split()[:7] == ["g1_standing", "2", "5", "42", "3.0e-03", "none", "FAIL"]
    assert lines[2].split()[:2] == ["fr3_cubes", "-"] and "ERROR robot file broke" in lines[2]


def test_regress_with_a_device_this_machine_lacks_is_an_input_error(capsys):
    """Exit 2 and one error line (it used to exit 1 with a FAILED table), as ``regress --help`` promises."""
    rc, out, err = run(capsys, "regress", "quadruped", "--device", "foo")
    assert rc == 2 and out == "" and "newton-branch regress: error: --device 'foo': no such Warp device" in err


@pytest.mark.slow
def test_regress_a_contact_scene_fills_its_columns(capsys):
    rc, out, err = run(capsys, "regress", "quadruped_contact")
    assert rc == 0, out + err
    row = next(line for line in out.splitlines() if line.startswith("quadruped_contact"))
    name, worlds, substeps, rows_max, worst, *_ = row.split()
    assert (worlds, substeps) == ("2", "5") and int(rows_max) > 0 and float(worst) < 2e-4 and row.rstrip().endswith("pass")
    assert "side by side, 5 substeps on cpu (a first run compiles its kernels: up to minutes) ..." in err


@pytest.mark.slow
def test_regress_passes_on_a_subset(capsys):
    paths = [ROOT / "scenes" / "quadruped.toml", ROOT / "scenes" / "ur10.toml"]
    rc, out, err = run(capsys, "regress", *paths, "--batch", 2)
    assert rc == 0, out + err
    lines = out.splitlines()
    assert lines[0].startswith("scene") and "gate" in lines[0]
    for p in paths:
        assert any(line.startswith(p.stem) and line.rstrip().endswith("pass") for line in lines)
    assert f"{len(paths)}/{len(paths)} scenes pass" in out


@pytest.mark.slow
def test_regress_every_shipped_scene(capsys):
    """Every shipped scene (fixed and free roots, several end-effectors, joint limits, locked joints,
    posture) passes the matched-accuracy gate of branch against native."""
    rc, out, err = run(capsys, "regress", "--batch", 2)  # default: every shipped scene
    assert rc == 0, out + err
    n = len(list((ROOT / "scenes").glob("*.toml")))
    assert f"{n}/{n} scenes pass" in out


class _StartPose(ik.IKSolverNative):
    """Newton's IKSolver doing no LM iteration: each problem's best seed as sampled."""

    def step(self, joint_q_in, joint_q_out, iterations=50, step_size=1.0):
        super().step(joint_q_in, joint_q_out, iterations=0, step_size=step_size)


def test_regress_fails_on_a_solver_that_returns_the_start(capsys, tmp_path, rng):
    """A 'branch' that does no LM iteration (returns the best start pose) fails the gate against native:
    exit 1, a table with FAIL and the reason; a scene with an unknown link is an ERROR row."""
    seed = int(rng.integers(1 << 30))
    _scene(tmp_path, QUADRUPED + f"[targets]\nseed = {seed}\n", "a_quad.toml")
    _scene(tmp_path, QUADRUPED + 'end_effectors = ["no_such_link"]\n', "b_bad.toml")

    def start_pose(model, n, objectives, **kwargs):
        for key in ik.BRANCH_KEYWORDS:  # IKSolverBranch's own keywords; the IKSolver ones go on
            kwargs.pop(key, None)
        return _StartPose(model, n, objectives, **kwargs)

    registry.register("ik", "branch", start_pose, replace=True)
    try:
        rc, out, _ = run(capsys, "regress", tmp_path)
    finally:
        registry.unregister("ik", "branch")
    assert rc == 1
    row = next(line for line in out.splitlines() if line.startswith("a_quad"))
    assert "FAIL" in row and "position_max" in row
    worse, problems = map(int, re.search(r"worse than native on (\d+) of (\d+) problems", row).groups())
    assert 0 < worse <= problems  # the start pose trails native's solutions problem by problem
    err_row = next(line for line in out.splitlines() if line.startswith("b_bad"))
    assert "ERROR" in err_row and "no_such_link" in err_row
    assert "0/2 scenes pass" in out and "FAILED: a_quad, b_bad" in out
    assert registry.get("ik", "branch") is ik.IKSolverBranch  # the built-in is back
