"""THREAD workers, table-driven (``Schedule.serial``, ``levels``, ``paths``): ``codegen.thread`` kernels."""

from __future__ import annotations

import warp as wp

from ...codegen import thread
from .base import Driver


class ThreadDriver(Driver):
    """One thread per (instance, group). Serial: one fused launch per solve; levels and paths: one up
    launch per launch of the schedule, then one down launch each in reverse."""

    def run(self, inject, rhs_in, cols, refactor: bool, down: bool) -> None:
        fa = self.fa
        common = dict(block_dim=fa.front_block_dim, device=fa.device)
        split, n = column_axis(cols, refactor)
        if fa.schedule.one_launch:  # factor, up and down in one launch (always solves)
            wp.launch(thread.fused_kernel, dim=fa.B * n, **common,
                      inputs=[fa.tables, fa.work, fa.flags, fa.X, fa.S, inject, rhs_in, fa.group_start, fa.group_fronts,
                              int(refactor), cols, split])
            return
        for launch in fa.schedule.launches:
            wp.launch(thread.up_kernel, dim=fa.B * len(launch) * n, **common,
                      inputs=[fa.tables, fa.work, fa.flags, fa.X, fa.S, inject, rhs_in, fa.group_start, fa.group_fronts,
                              launch[0], int(refactor), cols, len(launch), split])
        if down:
            down_sweep(fa, cols)

    def kernels(self, cuda: bool | None = None) -> list:
        return [thread.fused_kernel] if self.fa.schedule.one_launch else [thread.up_kernel, thread.down_kernel]


def column_axis(cols, refactor: bool) -> tuple[int, int]:
    """``(split, threads per (instance, group))``: a sweep of several columns on kept factors runs a thread
    per column (the columns are independent); a refactoring sweep runs its columns in the thread that factors."""
    split = int(not refactor and cols.n > 1)
    return split, (cols.n if split else 1)


def down_sweep(fa, cols) -> None:
    """The table-driven downward sweep: one launch per launch of the schedule, parents first, a thread per
    column (the factors are complete by now)."""
    split, n = column_axis(cols, refactor=False)
    for launch in reversed(fa.schedule.launches):
        wp.launch(thread.down_kernel, dim=fa.B * len(launch) * n, block_dim=fa.front_block_dim, device=fa.device,
                  inputs=[fa.tables, fa.work, fa.X, fa.S, fa.group_start, fa.group_fronts, launch[0], cols, len(launch), split])
