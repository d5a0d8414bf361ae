"""Compile the CUDA modules a test run on the GPU machine needs, ahead of time, on a machine without a GPU.

Runs the same tests here, on the CPU, with the same fixed seed (``NEWTON_BRANCH_TEST_SEED``) and the
derandomized hypothesis profile (``NEWTON_BRANCH_HYPOTHESIS=ci``), records every module each compiled
solver loads at the block size CUDA loads it at, compiles each for one CUDA architecture
(``bench/prebuild.py``'s ``compile_all``) and packs the kernel cache as ``.tar.gz`` for
``bench/device_layout.sh`` to unpack on the GPU machine (a stale cache costs time, never correctness).
bench/README.md ("prebuild_tests.py") has the details.

Usage:
    NEWTON_BRANCH_TEST_SEED=1 python bench/prebuild_tests.py --out .gpu/kc-tests.tgz -- tests/test_solver.py
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench import prebuild
from bench.common import ROOT, write_json


def modules_of_tests(pytest_args: list[str]) -> tuple[dict, int]:
    """Run pytest on ``pytest_args`` (on the CPU) and return ``({(id(module), block_dim): module}, exit code)``:
    every module of every solver compiled meanwhile, at its CUDA block size."""
    import pytest

    from newton_branch.runtime import solver as solver_module

    found = {}
    real_init = solver_module.Solver.__init__

    def recording_init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        prebuild.record_solver(found, self)

    solver_module.Solver.__init__ = recording_init
    try:
        code = pytest.main(["-p", "no:cacheprovider", "-q", *pytest_args])
    finally:
        solver_module.Solver.__init__ = real_init
    return found, int(code)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--arch", type=int, default=90, help="CUDA SM architecture (90: H100, H200)")
    parser.add_argument("--out", default=str(ROOT / ".gpu" / "kc-tests.tgz"))
    parser.add_argument("--build-dir", default=str(ROOT / ".gpu" / "kernel-build-tests"),
                        help="kernel cache compiled into (kept: unchanged modules are not compiled again)")
    parser.add_argument("pytest_args", nargs="*", default=["tests/test_solver.py"], help="what pytest runs (after --)")
    args = parser.parse_args(argv)
    if "NEWTON_BRANCH_TEST_SEED" not in os.environ:
        parser.error("set NEWTON_BRANCH_TEST_SEED to the seed the GPU run will use (bench/test_on_device.sh: 1 by default)")
    os.environ.setdefault("NEWTON_BRANCH_HYPOTHESIS", "ci")
    t0 = time.perf_counter()
    found, code = modules_of_tests(args.pytest_args)
    recorded = time.perf_counter() - t0
    print(f"pytest exit {code}; {len(found)} (module, block size) pairs recorded in {recorded:.0f} s", flush=True)
    os.makedirs(args.build_dir, exist_ok=True)
    records = prebuild.compile_all(found, args.arch, args.build_dir)
    size = prebuild.pack(args.build_dir, Path(args.out), sorted({r["dir"] for r in records}))
    total = sum(r["seconds"] for r in records)
    summary = {"pytest_args": args.pytest_args, "seed": os.environ["NEWTON_BRANCH_TEST_SEED"], "modules": len(records),
               "compiled": sum(r["compiled"] for r in records), "compile_seconds": total, "record_seconds": recorded,
               "archive_bytes": size, "arch": args.arch}
    write_json(Path(args.out).with_suffix(".json"), {**summary, "records": records})
    print(json.dumps(summary))
    return code


if __name__ == "__main__":
    sys.exit(main())
