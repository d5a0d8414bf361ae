"""bench/summarize_tests.py: counts from a JUnit report and compiled-vs-cached module loads from a log."""

from __future__ import annotations

from bench import summarize_tests as mod

JUNIT = """<?xml version="1.0" encoding="utf-8"?>
<testsuites><testsuite name="pytest" errors="0" failures="1" skipped="1" tests="4" time="12.5">
<testcase classname="tests.test_solver" name="test_a" time="5.0"/>
<testcase classname="tests.test_solver" name="test_b" time="1.0"><skipped message="CPU only"/></testcase>
<testcase classname="tests.test_solver" name="test_c" time="2.0"><failure message="mismatch at 3&#10;detail">x</failure></testcase>
<testcase classname="tests.test_solver" name="test_d" time="4.5"/>
</testsuite></testsuites>
"""

LOG = """Module nb_serial_ab 668b91a load on device 'cuda:0' took 4628.02 ms  (compiled)
  Module nb_levels_cd 1234567 load on device 'cuda:0' took 2.00 ms  (cached)
Module nb_levels_ef 7654321 load on device 'cuda:0' took 3.00 ms  (cached)
test_solver.py ....
"""


def test_counts_reasons_and_module_loads(tmp_path):
    (tmp_path / "t.xml").write_text(JUNIT)
    (tmp_path / "t.log").write_text(LOG)
    junit = mod.junit_counts(str(tmp_path / "t.xml"))
    assert junit["totals"] == {"tests": 4, "failures": 1, "errors": 0, "skipped": 1, "time": 12.5}
    assert junit["skipped"] == [("tests.test_solver::test_b", "CPU only")]
    assert junit["failed"] == [("tests.test_solver::test_c", "mismatch at 3")]
    assert junit["slowest"][0] == (5.0, "tests.test_solver::test_a")
    loads = mod.module_loads(str(tmp_path / "t.log"))
    assert loads["count"] == {"compiled": 1, "cached": 2}
    assert abs(loads["ms"]["cached"] - 5.0) < 1e-9
    assert loads["compiled"] == [(4628.02, "nb_serial_ab")]
