"""The end of one tuned cell and of a tuning run, shared by the IK tuner (``apps.tune``) and the
trajectory tuner (``apps.tune_trajectory``): the winner into the cell and the tuning cache, then the
cache saved."""

from __future__ import annotations

import time
from collections.abc import Callable


def finish_cell(cell: dict, cell_t0: float, tc, key: dict, entry: dict, label: str, log: Callable[[str], None]) -> None:
    """A timed cell's winner (the fastest gate-passing candidate) into ``cell`` and, with ``entry``'s
    fields, into the tuning cache under ``key``; ``seconds`` since ``cell_t0``. Nothing is recorded
    when no candidate passed."""
    native_ms = cell["native_ms"]
    passing = [c for c in cell["candidates"] if c.get("gate_passed")]
    cell["seconds"] = time.perf_counter() - cell_t0
    if not passing:
        cell.update(winner=None, winner_ms=None, speedup_over_native=None)
        log(f"{label}: no candidate passed the gate within the budget; nothing recorded")
        return
    best = min(passing, key=lambda c: c["ms"])
    cell.update(winner=best["configuration"], winner_ms=best["ms"], speedup_over_native=native_ms / best["ms"])
    tc.record({"key": key, **entry, "winner": best["configuration"], "winner_ms": best["ms"], "native_ms": native_ms,
               "candidates": cell["candidates"], "skipped": cell["skipped"]})
    log(f"{label}: winner {best['configuration']} {best['ms']:.4g} ms ({native_ms / best['ms']:.2f}x native) of "
        f"{len(passing)} gate-passing candidate(s), {cell['seconds']:.0f} s")


def finish_record(record: dict, tc, t0: float, log: Callable[[str], None]) -> dict:
    """Save the cache where a cell has a winner; ``elapsed_s`` since ``t0``."""
    if any(c["winner"] for c in record["cells"]):
        tc.save()
        log(f"wrote the tuning cache {tc.path}")
    record["elapsed_s"] = time.perf_counter() - t0
    return record
