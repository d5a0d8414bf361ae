"""Newton 1.8's own Steel tests (``newton/tests/steel/``, shipped in its wheel) with ``SolverSteelBranch`` in place
of ``SolverSteel`` (``tests/newton_steel_swap.py``, in a subprocess on the CPU): code written for Newton runs
unchanged on the adapter, so none of them fails, and the adapter replaced the factor of many of their solvers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

RUNNER = Path(__file__).with_name("newton_steel_swap.py")


@pytest.mark.slow
def test_newtons_own_steel_suite_passes_with_solversteelbranch_swapped_in(tmp_path):
    report = tmp_path / "steel-suite.json"
    env = {**os.environ, "CUDA_VISIBLE_DEVICES": ""}  # its CPU tests (the CUDA ones skip there)
    proc = subprocess.run([sys.executable, str(RUNNER), str(report)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=3000)
    assert report.exists(), f"the runner wrote no report (exit {proc.returncode}):\n{proc.stderr[-4000:]}"
    r = json.loads(report.read_text())
    print(f"Newton's Steel suite with SolverSteelBranch: {r['run']} run, {r['skipped']} skipped (CUDA only), {len(r['failed'])} failed, "
          f"{len(r['environment'])} need USD (not installed) in {r['seconds']:.0f} s; {r['constructions']} solvers built, "
          f"{r['replaced']} with a replaced group; left native: {r['native_reasons']}")
    assert not r["failed"], "\n\n".join(f"{test}\n{trace}" for test, trace in r["failed"])
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert r["run"] - r["skipped"] >= 200 and r["replaced"] >= 100, r  # Newton 1.8.0: 245 run on the CPU, 133 replaced
    assert all("test_physx_attributes_import_from_usd" in test for test, _ in r["environment"]), r["environment"]
