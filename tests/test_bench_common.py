"""``bench.common``'s profile tables from Warp's CUDA activity records (the records are built here: the
timing itself needs a GPU and runs in the benchmarks' ``--profile``)."""

from __future__ import annotations

import pytest
import warp as wp

from bench.common import profile_activities, profile_line, profile_markdown


class Record:  # the fields of warp's TimingResult that the table reads
    def __init__(self, name, filter, elapsed):
        self.name, self.filter, self.elapsed = name, filter, elapsed


RECORDS = [Record("forward kernel solve_tile", wp.TIMING_KERNEL, 0.5), Record("forward kernel gather", wp.TIMING_KERNEL, 0.1),
           Record("forward kernel solve_tile", wp.TIMING_KERNEL, 0.7), Record("memset", wp.TIMING_MEMSET, 0.05),
           Record("memcpy DtoD", wp.TIMING_MEMCPY, 0.15), Record("forward kernel gather", wp.TIMING_KERNEL, 0.1),
           Record("array_fill", wp.TIMING_KERNEL_BUILTIN, 0.4)]


def test_activities_are_summed_by_name_largest_first():
    p = profile_activities(RECORDS)
    assert [e["kernel"] for e in p["kernels"]] == ["solve_tile", "array_fill", "gather", "memcpy DtoD", "memset"]
    assert [e["calls"] for e in p["kernels"]] == [2, 1, 2, 1, 1]
    assert p["kernels"][0]["ms"] == pytest.approx(1.2) and p["kernels"][2]["ms"] == pytest.approx(0.2)
    assert sum(e["share"] for e in p["kernels"]) == pytest.approx(1.0)
    assert p["kernels"][0]["share"] == pytest.approx(1.2 / 2.0)
    assert p["launches"] == 5 and p["kernel_ms"] == pytest.approx(1.8)  # Warp's built-in kernels are launches too
    assert p["memcpy"] == {"count": 1, "ms": pytest.approx(0.15)} and p["memset"] == {"count": 1, "ms": pytest.approx(0.05)}


def test_repeats_give_one_units_share_and_top_cuts_the_list():
    p = profile_activities(RECORDS, top=2, repeats=2)
    assert [e["kernel"] for e in p["kernels"]] == ["solve_tile", "array_fill"]
    assert p["kernels"][0]["calls"] == 1 and p["kernels"][0]["ms"] == pytest.approx(0.6)
    assert p["launches"] == 2.5 and p["kernel_ms"] == pytest.approx(0.9) and p["memcpy"]["count"] == 0.5
    assert p["kernels"][0]["share"] == pytest.approx(0.6)  # shares do not change with repeats


def test_line_and_markdown_name_the_largest_kernels():
    p = profile_activities(RECORDS)
    line = profile_line(p, n=2)
    assert line.startswith("5 launches, 1 copies, 1 clears, 1.800 ms of kernels; solve_tile x2 1.200 (60%)") and "gather" not in line
    table = profile_markdown(p, "FR3 B=1 T=128, branch").splitlines()
    assert table[0].startswith("**FR3 B=1 T=128, branch**: 5 launches") and table[2] == "| kernel | calls | ms | share |"
    assert table[4] == "| `solve_tile` | 2 | 1.200 | 60.0% |" and len(table) == 4 + 5
