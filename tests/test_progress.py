"""The commands' progress helper, Warp's log level under the library and the CLI, and the device check."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
import warp as wp

from newton_branch.apps import progress
from newton_branch.runtime import devices

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_a_step_says_what_it_does_then_how_long_it_took_and_what_it_compiled(tmp_path, monkeypatch):
    lines = []
    wp.init()  # before the cache folder is pointed elsewhere: init would resolve it again
    monkeypatch.setattr(wp.config, "kernel_cache_dir", str(tmp_path))
    (tmp_path / "wp_old").mkdir()
    with progress.step(lines.append, "building the solver", compiles=True) as s:
        (tmp_path / "wp_new").mkdir()  # Warp adds one module folder to its kernel cache
        (tmp_path / "not_a_module").mkdir()
    assert s.compiled == 1 and s.seconds >= 0.0
    assert lines[0] == "building the solver (a first run compiles its kernels: up to minutes) ..."
    assert lines[1].startswith("building the solver: done in ") and lines[1].endswith(
        " s (1 Warp module compiled, the rest from Warp's kernel cache)")
    with progress.step(lines.append, "again", compiles=True) as s:
        pass
    assert s.compiled == 0 and lines[-1].endswith("(every module from Warp's kernel cache)")
    with progress.step(lines.append, "timing 3 solves") as s:
        pass
    assert lines[-2:] == ["timing 3 solves ...", lines[-1]] and s.compiled is None and "(" not in lines[-1]


def test_a_failed_step_logs_no_done_line_and_none_silences_it():
    lines = []
    with pytest.raises(ValueError, match="bad"), progress.step(lines.append, "loading"):
        raise ValueError("bad")
    assert lines == ["loading ..."]
    with progress.step(None, "quiet", compiles=True) as s:
        pass
    assert s.compiled is not None


def test_plural():
    assert [progress.plural(n, "problem") for n in (0, 1, 2)] == ["0 problems", "1 problem", "2 problems"]
    assert progress.plural(1, "trajectory", "trajectories") == "1 trajectory"
    assert progress.plural(3, "trajectory", "trajectories") == "3 trajectories"


def test_check_device_names_the_option_and_the_devices():
    assert str(devices.check_device("cpu")) == "cpu" and devices.check_device(None) is wp.get_device()
    assert devices.check_device(wp.get_device("cpu")) is wp.get_device("cpu")
    assert "cpu" in devices.available()
    with pytest.raises(ValueError, match=r"^--device 'cuda:7': no such Warp device on this machine; available: cpu"):
        devices.check_device("cuda:7", "--device")
    with pytest.raises(ValueError, match=r"^device 'gpu': no such Warp device"):
        devices.check_device("gpu")


def _python(tmp_path, code: str) -> subprocess.CompletedProcess:
    script = tmp_path / f"script_{len(list(tmp_path.iterdir()))}.py"  # Warp compiles kernels from files, not from -c
    script.write_text(code)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=300, cwd=ROOT)


KERNEL = """
import warp as wp
@wp.kernel
def twice(a: wp.array(dtype=float)):
    a[wp.tid()] = 2.0 * a[wp.tid()]
wp.launch(twice, dim=2, inputs=[wp.ones(2, dtype=float, device="cpu")], device="cpu")
wp.synchronize()
print("level", wp.config.log_level)
"""


def test_the_library_quiets_warps_module_lines_unless_the_level_was_set(tmp_path):
    """A fresh process: importing the adapters lowers Warp's default level, so a launch prints no
    ``Module ... load`` line and no init banner; a level set before the import is kept."""
    quiet = _python(tmp_path, "import newton_branch.adapters.ik\n" + KERNEL)
    assert quiet.returncode == 0, quiet.stderr
    assert "Module " not in quiet.stdout and "initialized" not in quiet.stdout and f"level {wp.LOG_WARNING}" in quiet.stdout
    kept = _python(tmp_path, "import warp as wp\nwp.config.log_level = wp.LOG_DEBUG\nimport newton_branch.runtime\n" + KERNEL)
    assert kept.returncode == 0, kept.stderr
    assert f"level {wp.LOG_DEBUG}" in kept.stdout and "Module " in kept.stdout
    after = _python(tmp_path, "import newton_branch.runtime\nimport warp as wp\nwp.config.log_level = wp.LOG_INFO\nimport newton_branch.adapters\n" + KERNEL)
    assert "Module " in after.stdout, "a level set after the first import stays"


def test_the_cli_shows_warps_lines_only_with_verbose():
    cmd = [sys.executable, "-m", "newton_branch.apps.cli", "plan", "ur10"]
    plain = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    verbose = subprocess.run([*cmd, "--verbose"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert plain.returncode == verbose.returncode == 0, plain.stderr + verbose.stderr
    assert "Module " not in plain.stdout and "Module " in verbose.stdout and "initialized" in verbose.stdout


def test_a_step_that_starts_warp_counts_only_what_it_compiled(tmp_path):
    """The first step of a process may be the one that initializes Warp (a contact scene builds its worlds
    first): it must not count the whole kernel cache as compiled (it said "226 Warp modules compiled" for a
    0.2 s step that compiled none)."""
    run = _python(tmp_path, "from newton_branch.apps import progress\n"
                            "with progress.step(None, 'first use', compiles=True) as s:\n"
                            "    import warp as wp\n"
                            "    wp.zeros(1, device='cpu')\n"
                            "print('compiled', s.compiled)\n")
    assert run.returncode == 0, run.stderr
    assert "compiled 0" in run.stdout, run.stdout
