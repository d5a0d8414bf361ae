"""bench/first_solve.py: the rows and the table from the two commands' JSON records, and the commands."""

from __future__ import annotations

import sys
from types import SimpleNamespace

from bench import first_solve as bench


def _branch(first, final, first_s, background_s, source="cost model"):
    return {"first_solve_s": first_s, "configurations": {"first": first, "final": final}, "background_compile_s": background_s,
            "configuration": {"source": source, "why": "w", "configuration": final}, "time_per_solve_s": 0.002,
            "device_name": "NVIDIA H200", "dofs": 51, "batch": 64}


def test_rows_pass_within_a_quarter_of_native_on_auto_s_choice():
    ok = bench.row("h1", _branch("tree/levels", "tree/serial+specialize", 20.0, 300.0), {"first_solve_s": 300.0}, 0.25)
    assert ok["passed"] and ok["ratio"] == 20.0 / 300.0 and ok["configurations"]["final"] == "tree/serial+specialize"
    slow = bench.row("h1", _branch("tree/levels", "tree/serial+specialize", 80.0, 300.0), {"first_solve_s": 300.0}, 0.25)
    assert not slow["passed"] and slow["ratio"] > 0.25
    given = bench.row("h1", _branch("tree/levels", "tree/serial+specialize", 20.0, 300.0, source="given"), {"first_solve_s": 300.0}, 0.25)
    assert not given["passed"]  # the final configuration must be auto's choice
    broken = bench.row("g1", {"error": "exit 1: boom"}, {"first_solve_s": 250.0}, 0.25)
    assert not broken["passed"] and broken["branch_error"] == "exit 1: boom" and "ratio" not in broken


def test_table_has_a_line_per_robot_with_first_final_background_and_native():
    rows = [bench.row("ur10", _branch("tree/serial+specialize", "tree/serial+specialize", 9.5, None), {"first_solve_s": 240.0}, 0.25),
            bench.row("g1", {"error": "timed out after 1500 s"}, {"first_solve_s": 250.0}, 0.25)]
    text = bench.table(rows)
    lines = text.splitlines()
    assert lines[0].startswith("| robot | first solve [s] | first configuration | final configuration | background compile [s] | native")
    assert lines[2] == "| ur10 | 9.5 | tree/serial+specialize | tree/serial+specialize | - | 240.0 | 0.04 |"
    assert lines[3].startswith("| g1 | - | - | - | - | 250.0 | timed out after 1500 s |")


def test_commands_are_the_ik_command_for_branch_and_native():
    args = SimpleNamespace(batch=None, device="cuda:0")
    assert bench.command("h1", "branch", args) == [sys.executable, "-m", "newton_branch.apps.cli", "ik", "h1", "--json", "--solver", "branch",
                                                   "--device", "cuda:0"]
    args = SimpleNamespace(batch=4, device=None)
    assert bench.command("ur10", "native", args)[-4:] == ["--solver", "native", "--batch", "4"]
    from newton_branch.apps.cli import _parser

    parsed = _parser().parse_args(bench.command("h1", "branch", SimpleNamespace(batch=4, device="cpu"))[3:])
    assert (parsed.command, parsed.robot, parsed.json, parsed.solver, parsed.batch) == ("ik", "h1", True, "branch", 4)


LOG = """[   0.4 s] starting (a first run compiles Warp kernels: ...)
[  20.3 s] compiling the branch solver and solving once (17 starts x 64 problems, 24 LM iterations): done in 12.1 s (9 Warp modules compiled)
[  20.3 s] compiling the fast kernels (tree/serial+specialize) in another process; solving meanwhile runs tree/levels ...
[  35.3 s] still compiling tree/serial+specialize: 15 s
"""


def test_a_command_cut_short_is_read_from_its_progress_lines():
    """A branch command stopped while the chosen configuration compiles: its first solve from the solve's end line;
    the final configuration only once it has landed; native stopped before solving bounds its first call."""
    got = bench.from_log(LOG)
    assert got == {"first_solve_s": 20.3, "from_log": True, "configurations": {"first": "tree/levels", "final": None}}
    landed = bench.from_log(LOG + "[ 300.1 s] tree/serial+specialize compiled in another process in 281.5 s; it runs from now on\n")
    assert landed["configurations"]["final"] == "tree/serial+specialize" and landed["background_compile_s"] == 281.5
    assert bench.from_log("[   0.4 s] starting\n") == {}
    r = bench.row("h1", {"error": "timed out after 540 s", **landed}, {"error": "timed out after 540 s", "ran_s": 540.0}, 0.25)
    assert r["passed"] and r["native_first_solve_s_min"] == 540.0 and r["ratio"] == 20.3 / 540.0
    assert "| > 540 |" in bench.table([r])
    assert not bench.row("h1", {"error": "timed out", **got}, {"first_solve_s": 300.0}, 0.25)["passed"]  # the final one never landed
