"""Newton's own Steel tests (``newton/tests/steel/``, shipped in its wheel) with ``SolverSteelBranch`` in place
of ``SolverSteel`` under every name they import it by, set before they are imported (``from newton.solvers import
SolverSteel`` then binds the adapter). Run as a script, with unittest as Newton's own runner does (its tests check
their stdout at the file-descriptor level, which pytest's capture and progress output disturb)::

    python tests/newton_steel_swap.py REPORT.json [MODULE ...]   # modules: test_propagation ... (default: all)

``REPORT.json``: ``{"run", "failures", "errors", "skipped", "failed": [[test, traceback]], "environment",
"seconds", "constructions", "replaced", "native_reasons"}``: every construction of the adapter is recorded
(whether it replaced a group, and why the others stayed native); ``environment`` lists the tests that failed
only because an optional importer Newton's test needs is not installed (``OPTIONAL``: USD; they fail the same
without the swap, and pass with it where USD is installed). Exit status 0 when nothing else failed. Warp
compiles at its default optimization level, the one Newton's tests are written for (at ``-O0``, as
``tests/conftest.py`` sets for ours, 33 of its torsion checks against host rounding fail without the swap too).
"""

from __future__ import annotations

import collections
import importlib.util
import json
import sys
import time
import unittest
from pathlib import Path

import newton.solvers
import newton.tests.steel
from newton._src import solvers as _solvers
from newton._src.solvers import steel as _steel
from newton._src.solvers.steel import solver_steel as _solver_steel

from newton_branch.adapters.contact import SolverSteelBranch

SWAPPED = ((newton.solvers, "SolverSteel"), (_solvers, "SolverSteel"), (_steel, "SolverSteel"), (_solver_steel, "SolverSteel"))
STEEL_TESTS = Path(newton.tests.steel.__file__).parent
RECORD = {"constructions": 0, "replaced": 0, "native_reasons": collections.Counter()}
OPTIONAL = ("pxr", "newton_usd_schemas")  # Newton's USD importer (newton[importers]): not a test dependency here


def swap() -> None:
    """``SolverSteelBranch`` under Newton's names of ``SolverSteel``, each construction recorded in ``RECORD``."""
    for module, name in SWAPPED:
        if getattr(module, name, None) is not None:
            setattr(module, name, SolverSteelBranch)
    choose = SolverSteelBranch._choose_groups

    def recorded(self, model):
        native = choose(self, model)
        RECORD["constructions"] += 1
        RECORD["replaced"] += bool(self._branch_groups)
        RECORD["native_reasons"].update(native.values())
        return native

    SolverSteelBranch._choose_groups = recorded


def run(modules: list[str]) -> dict:
    """Run Newton's Steel test ``modules`` (all ``test_*.py`` when empty) on the swapped names; the report."""
    swap()
    loader = unittest.TestLoader()
    top = str(STEEL_TESTS.parents[2])  # site-packages: the tests import themselves as newton.tests.steel.*
    if modules:
        suite = unittest.TestSuite(loader.loadTestsFromName(f"newton.tests.steel.{m}") for m in modules)
    else:
        suite = loader.discover(str(STEEL_TESTS), pattern="test_*.py", top_level_dir=top)
    t = time.perf_counter()
    result = unittest.TextTestRunner(stream=sys.stderr, verbosity=1).run(suite)
    failed, environment = [], []
    for test, trace in result.failures + result.errors:
        missing = [m for m in OPTIONAL if f"No module named '{m}'" in trace.strip().splitlines()[-1] and importlib.util.find_spec(m) is None]
        (environment if missing else failed).append([str(test), trace])
    return {"run": result.testsRun, "failures": len(result.failures), "errors": len(result.errors), "skipped": len(result.skipped),
            "failed": failed, "environment": environment, "seconds": time.perf_counter() - t, **RECORD,
            "native_reasons": dict(RECORD["native_reasons"])}


if __name__ == "__main__":
    report = run(sys.argv[2:])
    Path(sys.argv[1]).write_text(json.dumps(report, indent=1))
    sys.exit(1 if report["failed"] else 0)
