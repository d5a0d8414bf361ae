"""bench/gpu_recipe.py: every command the GPU machine's script runs is one its benchmark accepts.

Each command is parsed by its own script's argument parser (the parse stops there: nothing runs), so a
renamed flag, a configuration name the spelling refuses or a robot the benchmark lacks fails here, on the
CPU, instead of in a GPU call.
"""

from __future__ import annotations

import argparse
import importlib
import shlex
import subprocess
import sys

import pytest

from bench import gpu_recipe as recipe
from bench.common import ROOT


class _Parsed(Exception):
    def __init__(self, args):
        self.args_ = args


def parse(command: str) -> tuple[str, argparse.Namespace]:
    """``command`` (``python bench/NAME.py ARGS``) parsed by ``bench.NAME``'s own parser, nothing run."""
    words = shlex.split(command)
    assert words[:1] == ["python"] and words[1].startswith("bench/") and words[1].endswith(".py"), command
    script = words[1][len("bench/"):-len(".py")]
    module = importlib.import_module(f"bench.{script}")
    original = argparse.ArgumentParser.parse_args

    def stop(self, args=None, namespace=None):
        raise _Parsed(original(self, args, namespace))

    argparse.ArgumentParser.parse_args = stop
    try:
        module.main(words[2:])
    except _Parsed as parsed:
        return script, parsed.args_
    finally:
        argparse.ArgumentParser.parse_args = original
    raise AssertionError(f"{command}: main() returned without parsing its arguments")


def recipe_lines(*args: str) -> list[tuple[str, str]]:
    out = subprocess.run([sys.executable, "bench/gpu_recipe.py", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [tuple(line.split("\t", 1)) for line in out.splitlines()]


def test_every_compile_job_parses_and_writes_under_tmp_res():
    jobs = recipe_lines("compile")
    names = [name for name, _ in jobs]
    assert len(names) == len(set(names)), "job names repeat: their logs would overwrite each other"
    groups = {name.split("-")[0] for name in names}
    assert groups == set(recipe.GROUPS)
    for name, command in jobs:
        script, args = parse(command)
        assert str(args.out).startswith("/tmp/res/compile/"), (name, args.out)
        assert args.batches == [1] if script != "trajectory" else args.problems == [1], (name, command)


@pytest.mark.parametrize("action", ["ik", "contact", "trajectory"])
def test_each_timed_action_is_its_map_inside_the_limit(action):
    ((name, command),) = recipe_lines(action, "500")
    script, args = parse(command)
    assert (name, script) == (action, action)
    assert args.time_limit == 440, "the bench's own limit stops new cells 60 s inside the call's"
    assert str(args.out) == f"/tmp/res/{action}"
    ((_, overridden),) = recipe_lines(action, "500", "--time-limit", "100")
    assert parse(overridden)[1].time_limit == 100, "an appended argument overrides the recipe's"


def test_the_maps_cover_the_issues_cells():
    _, ik = parse(recipe_lines("ik", "500")[0][1])
    assert ik.robots == list(recipe.IK_ROBOTS) and ik.batches == [1, 16, 256, 1024, 4096, 16384]
    _, contact = parse(recipe_lines("contact", "500")[0][1])
    assert contact.scenes == ["anymal", "cubes", "g1"] and contact.batches == [1, 16, 256, 1024, 4096, 16384]
    _, traj = parse(recipe_lines("trajectory", "500")[0][1])
    assert traj.robots == ["ur10", "fr3", "allegro", "g1", "h1"] and traj.problems == [1, 16, 256] and traj.frames == [32, 128, 512]


def test_bad_requests_are_refused():
    for args in (["compile", "nosuchgroup"], ["ik"], ["ik", "soon"]):
        run = subprocess.run([sys.executable, "bench/gpu_recipe.py", *args], cwd=ROOT, capture_output=True, text=True)
        assert run.returncode == 2 and run.stdout == "", (args, run.stdout, run.stderr)


def test_bench_has_at_most_two_shell_scripts():
    scripts = sorted(p.name for p in (ROOT / "bench").glob("*.sh"))
    assert scripts == ["gpu.sh", "pyroki_kit.sh"], scripts
