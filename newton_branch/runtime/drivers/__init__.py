"""Drivers: how a compiled solver launches its fronts, one per worker kind (paper Sec. III-C).

* ``thread.ThreadDriver`` — THREAD workers, table-driven (serial, levels, paths);
* ``lanes.LanesDriver`` — LANES workers, table-driven (instance_blocks);
* ``block.BlockDriver`` — BLOCK workers on shared-memory tiles, table-driven or plan-specialised
  (cooperative, fused);
* ``specialized.SpecializedDriver`` — plan-specialised THREAD and LANES kernels (serial, instance_blocks).

Every driver runs ``run(inject, rhs_in, cols, refactor, down)``: assemble (the matrix only if
``refactor``), factor and sweep up every front, then down if ``down`` (one-launch schedules always
solve), with responses ``A^T v`` injected from ``rhs_in``. ``make`` picks the driver of a schedule.
"""

from __future__ import annotations

from ...schedule import Worker
from .base import Driver, FrontArrays


def make(fa: FrontArrays, specialize: bool, host_tables: dict, provenance, **block_options) -> Driver:
    """The driver of ``fa.schedule`` (plan-specialised where ``specialize``)."""
    worker = fa.schedule.worker
    if worker is Worker.BLOCK:
        from .block import BlockDriver

        return BlockDriver(fa, specialize, host_tables, provenance, **block_options)
    if specialize:
        from .specialized import SpecializedDriver

        return SpecializedDriver(fa, host_tables, provenance)
    if worker is Worker.LANES:
        from .lanes import LanesDriver

        return LanesDriver(fa)
    from .thread import ThreadDriver

    return ThreadDriver(fa)


__all__ = ["Driver", "FrontArrays", "make"]
