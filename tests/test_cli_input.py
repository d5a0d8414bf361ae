"""What a newcomer's first mistakes and first scenes print: a wrong robot or link refused before Newton is
imported, with the links the file has; a robot file without its meshes as one line, not one per mesh."""

from __future__ import annotations

import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from newton_branch import assets
from newton_branch.apps import cli, robots

ROOT = Path(__file__).resolve().parents[1]
PROBE = """import sys, time
t0 = time.perf_counter()
from newton_branch.apps.cli import main
rc = main(sys.argv[1:])
print(f"rc={rc} newton={'newton' in sys.modules} warp={'warp' in sys.modules} seconds={time.perf_counter() - t0:.2f}")
"""


@pytest.mark.parametrize(("argv", "message"), [
    (["ik", "ur11"], "no robot named 'ur11': the shipped robots are ur10, fr3,"),
    (["ik", "ur10", "--ee", "nosuchlink"], "end-effector link 'nosuchlink': ur10 has no link of that name; its links (fixed-joint links "
                                          "merged into their parents): shoulder_link, upper_arm_link, forearm_link, wrist_1_link, wrist_2_link, "
                                          "wrist_3_link"),
    (["traj", "g1", "--frames", "4", "--ee", "left_hand"], "end-effector link 'left_hand': g1 has no link of that name; its links"),
    (["plan", "quadruped.urdf", "--ee", "LF_FOOT"], "end-effector link 'LF_FOOT': quadruped has no link of that name; its links"),
    (["ik", "ur10", "--solver", "fancy"], "--solver: unknown solver 'fancy'; available: branch, native"),
    (["ik", "ur10", "--compare", "native", "--solver", "native"], "--compare native with --solver native"),
    (["ik", "no/such/robot.urdf"], "robot file 'no/such/robot.urdf' does not exist"),
])
def test_a_wrong_name_is_refused_before_newton_or_warp_is_imported(tmp_path, argv, message):
    """A fresh process: exit 2, one error line, and neither Newton nor Warp imported (their imports take
    seconds; the error used to come after them, 5-7 s, behind three progress lines)."""
    script = tmp_path / "probe.py"
    script.write_text(PROBE)
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, str(script), *argv], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    wall = time.perf_counter() - t0
    assert run.stdout.startswith("rc=2 newton=False warp=False"), (run.stdout, run.stderr)
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"newton-branch {argv[0]}: error: ") and message in lines[0], run.stderr
    assert wall < 10, f"{wall:.1f} s for an input error (the process itself reported {run.stdout.split('seconds=')[1].strip()} s)"


CASES = [(name, None) for name in assets.names()] + [(name, floating) for name in ("ur10", "anymal", "g1") for floating in (True, False)]


@pytest.mark.parametrize(("name", "floating"), [*CASES, ("quadruped.urdf", None), ("nv_humanoid.xml", True)], ids=str)
def test_the_links_read_from_the_text_are_the_bodies_newton_makes(name, floating):
    """``robots.link_names`` (what ``--ee`` is checked against before any import) is the set of body names
    Newton's importer leaves after collapsing the fixed joints, for every shipped robot with and without a
    free root, a bundled URDF and a bundled MJCF."""
    source = robots.resolve(name)
    loaded = robots.load_robot(name, floating=floating)
    art = loaded.articulation
    text = robots.link_names(source.path, source.floating if floating is None else floating)
    assert sorted(text) == sorted(art.short_name(b) for b in range(art.n_bodies))


def test_a_robot_without_its_meshes_is_one_warning_naming_what_collides():
    """The G1's 35 missing mesh files: one ``MissingMeshWarning`` instead of Newton's warning per file; it
    names the links left without a collision shape and says the feet collide through their spheres."""
    import newton

    source = robots.resolve("g1")
    robots._NOTED.discard(source.path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):  # a contact scene imports its robot twice (placing it, then the worlds): one note
            robots.add_robot(newton.ModelBuilder(), source.path, False, floating=True, collapse_fixed_joints=True)
    assert not [w for w in caught if "does not exist" in str(w.message)], [str(w.message) for w in caught][:3]
    (note,) = [str(w.message) for w in caught if w.category is robots.MissingMeshWarning]
    assert note.startswith("g1_29dof_rev_1_0.urdf: its 35 mesh files are not shipped")
    assert "no collision shape: pelvis_contour_link, left_hip_pitch_link," in note and "torso_link" in note
    assert "the file's primitives collide: sphere on left_ankle_roll_link, right_ankle_roll_link; cylinder on" in note
    no_shape = note.split("no collision shape: ")[1].split(";")[0]
    assert "ankle_roll" not in no_shape


def test_the_cli_prints_that_warning_as_one_line(capsys, monkeypatch):
    passed_on = []
    monkeypatch.setattr(warnings, "showwarning", lambda *a, **k: passed_on.append(a[0]))
    show = cli._one_line_notes("run")
    show(robots.MissingMeshWarning("fr3_franka_hand.urdf: its 11 mesh files are not shipped"), robots.MissingMeshWarning, "x.py", 1)
    assert capsys.readouterr().err == "newton-branch run: note: fr3_franka_hand.urdf: its 11 mesh files are not shipped\n"
    other = UserWarning("other")
    show(other, UserWarning, "x.py", 1)
    assert passed_on == [other] and capsys.readouterr().err == ""  # every other warning to the hook before it
