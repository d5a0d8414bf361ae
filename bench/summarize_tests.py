"""Summarise a device test run (``bash bench/gpu.sh tests``) from its JUnit report and log.

    python bench/summarize_tests.py bench/results/h100/tests-cuda.xml bench/results/h100/tests-cuda.log \
        --card "NVIDIA H100 80GB HBM3" > bench/results/h100/tests-cuda.md

The JUnit file gives how many tests ran, failed, errored and were skipped (with the reasons), and the wall
time; the log's Warp module-load lines (``Module <name> <hash> load on device 'cuda:0' took <ms> ms
(compiled|cached)``) split the time spent loading modules into NVRTC compiles (a stale or missing carried
cache) and cache loads, so that the next run can be planned.
"""

from __future__ import annotations

import argparse
import re
import xml.etree.ElementTree as ET
from collections import Counter

LOAD = re.compile(r"^Module (\S+) \S+ load on device '([^']+)' took ([0-9.]+) ms\s+\((compiled|cached)\)")


def junit_counts(path: str) -> dict:
    """Totals over every ``<testsuite>`` of a JUnit file, plus the skipped tests' reasons and the slowest cases."""
    root = ET.parse(path).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    totals = Counter()
    for suite in suites:
        for key in ("tests", "failures", "errors", "skipped"):
            totals[key] += int(suite.get(key, 0))
        totals["time"] += float(suite.get("time", 0.0))
    skipped, failed, cases = [], [], []
    for case in root.iter("testcase"):
        name = f"{case.get('classname')}::{case.get('name')}"
        cases.append((float(case.get("time", 0.0)), name))
        for child in case:
            if child.tag == "skipped":
                skipped.append((name, child.get("message", "")))
            elif child.tag in ("failure", "error"):
                failed.append((name, (child.get("message") or "").splitlines()[0][:200] if child.get("message") else child.tag))
    cases.sort(reverse=True)
    return {"totals": dict(totals), "skipped": skipped, "failed": failed, "slowest": cases[:10]}


def module_loads(path: str) -> dict:
    """Module loads in a log: count and milliseconds, compiled vs cached."""
    count, ms = Counter(), Counter()
    compiled = []
    with open(path, errors="replace") as log:
        for line in log:
            match = LOAD.match(line.strip())
            if match:
                name, _, took, how = match.groups()
                count[how] += 1
                ms[how] += float(took)
                if how == "compiled":
                    compiled.append((float(took), name))
    compiled.sort(reverse=True)
    return {"count": dict(count), "ms": dict(ms), "compiled": compiled}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("junit")
    parser.add_argument("log")
    parser.add_argument("--card", required=True, help="the GPU's name, as nvidia-smi or Warp reports it")
    parser.add_argument("--command", default="bash bench/gpu.sh tests 540")
    args = parser.parse_args()
    junit, loads = junit_counts(args.junit), module_loads(args.log)
    t = junit["totals"]
    passed = t["tests"] - t["failures"] - t["errors"] - t["skipped"]
    print(f"# Solver tests on CUDA: {args.card}\n")
    print(f"Command: `{args.command}` (NEWTON_BRANCH_TEST_DEVICE=cuda, NEWTON_BRANCH_HYPOTHESIS=ci, seed 1).\n")
    print(f"- tests {t['tests']}: passed {passed}, failed {t['failures']}, errors {t['errors']}, skipped {t['skipped']}")
    print(f"- pytest wall time {t['time']:.1f} s")
    for how in ("compiled", "cached"):
        print(f"- modules {how}: {loads['count'].get(how, 0)}, {loads['ms'].get(how, 0.0) / 1000:.1f} s")
    test_s = t["time"] - sum(loads["ms"].values()) / 1000
    print(f"- testing (wall time less module loads): {test_s:.1f} s")
    if junit["skipped"]:
        print("\nSkipped:")
        for name, why in junit["skipped"]:
            print(f"- `{name}`: {why}")
    if junit["failed"]:
        print("\nFailed:")
        for name, why in junit["failed"]:
            print(f"- `{name}`: {why}")
    if loads["compiled"]:
        print("\nCompiled on the device (not in the carried cache):")
        for took, name in loads["compiled"][:20]:
            print(f"- {name}: {took / 1000:.1f} s")
    print("\nSlowest tests:")
    for took, name in junit["slowest"]:
        print(f"- {took:.1f} s `{name}`")


if __name__ == "__main__":
    main()
