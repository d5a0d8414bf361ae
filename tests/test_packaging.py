"""The wheel holds every module of the source tree, the shipped robots and scenes, and the entry points.

The package list is derived from the tree (``setup.py``): ``newton_branch/`` as itself, ``adapters/``
as ``newton_branch.adapters``, ``scenes/`` as ``newton_branch.scenes``. This test builds the wheel
(no network: ``--no-build-isolation`` with the test extra's setuptools) and compares.
"""

from __future__ import annotations

import configparser
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from newton_branch import assets

ROOT = Path(__file__).resolve().parents[1]
MAPPED = {"newton_branch": "newton_branch", "adapters": "newton_branch/adapters", "scenes": "newton_branch/scenes"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> zipfile.ZipFile:
    out = tmp_path_factory.mktemp("wheel")
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    (path,) = out.glob("newton_branch-*.whl")
    return zipfile.ZipFile(path)


def _source_modules() -> set[str]:
    out = set()
    for folder, target in MAPPED.items():
        for path in (ROOT / folder).rglob("*.py"):
            rel = path.relative_to(ROOT / folder)
            if "__pycache__" not in rel.parts:
                out.add(f"{target}/{rel.as_posix()}")
    return out


def test_the_wheel_holds_every_module_of_the_tree(wheel):
    in_wheel = {n for n in wheel.namelist() if n.endswith(".py")}
    source = _source_modules()
    assert source - in_wheel == set(), f"modules missing from the wheel: {sorted(source - in_wheel)}"
    assert in_wheel - source == set(), f"modules in the wheel without a source file: {sorted(in_wheel - source)}"
    assert "newton_branch/codegen/linearize.py" in in_wheel and "newton_branch/adapters/ik/optimizer.py" in in_wheel


def test_the_wheel_ships_the_robots_and_scenes(wheel):
    names = set(wheel.namelist())
    for name in assets.names():
        assert f"newton_branch/assets/robots/{assets.entry(name).file}" in names, name
    for folder in {Path(assets.entry(n).file).parent for n in assets.names()}:
        assert f"newton_branch/assets/robots/{folder.as_posix()}/LICENSE" in names, folder
    assert "newton_branch/assets/robots/README.md" in names
    assert "newton_branch/tuning/cost_model.json" in names, "the cost model of order/schedule 'auto' ships"
    assert not [n for n in names if n.lower().endswith((".stl", ".dae", ".obj"))], "no meshes are shipped"
    scenes = {p.name for p in (ROOT / "scenes").glob("*.toml")} | {"quadruped_targets.npz", "README.md"}
    assert {f"newton_branch/scenes/{s}" for s in scenes} <= names
    size = sum(i.file_size for i in wheel.infolist() if i.filename.startswith("newton_branch/assets/robots/"))
    assert size < 1 << 20, f"{size} bytes of robot files"


def test_the_wheel_declares_the_builtin_solvers_as_entry_points(wheel):
    (ep_name,) = [n for n in wheel.namelist() if n.endswith(".dist-info/entry_points.txt")]
    eps = configparser.ConfigParser(delimiters=("=",))
    eps.read_string(wheel.read(ep_name).decode())
    assert set(eps["newton_branch.solvers"]) == {"ik:branch", "ik:native", "trajectory:branch", "trajectory:native",
                                                    "contact:branch", "contact:native"}
    for name, target in eps["newton_branch.solvers"].items():
        assert target.startswith(f"newton_branch.adapters.{name.split(':')[0]}:"), (name, target)
    assert eps["console_scripts"]["newton-branch"] == "newton_branch.apps.cli:main"
