"""BLOCK workers (``Schedule.cooperative``, ``Schedule.fused``): front operators on shared-memory tiles.

Per launch of the schedule: the THREAD gather (``thread.gather_kernel``: a thread per front row where a thread
per front would leave the device idle, ``ROW_GATHER_BELOW``) assembles the launch's fronts,
then one tile launch per kernel key factors them and sweeps up (``codegen.block``: table-driven, or
plan-specialised with literal fronts and offsets); the downward sweep is the THREAD ``down_kernel``.
"""

from __future__ import annotations

import itertools

import numpy as np
import warp as wp

from ...codegen import block, thread
from ...schedule import CPU_TILE_ARENA_BYTES
from .. import modules
from .base import Driver
from .thread import column_axis, down_sweep


def tile_budget(device, requested: int | None) -> int:
    """Shared memory per block for the tile schedules: the device's (CUDA: opt-in maximum; CPU: Warp's
    arena, beyond which the process dies), or ``requested`` up to it.

    Raises:
        ValueError: For a request above what the device allows.
    """
    limit = CPU_TILE_ARENA_BYTES if device.is_cpu else int(device.max_shared_memory_per_block)
    if requested is not None and requested > limit:
        raise ValueError(f"br.compile: shared_memory_budget={requested} B is more than {device} allows per block ({limit} B)")
    return limit if requested is None else int(requested)


# Below this many (instance, front, column) threads, the gather runs a thread per front row: at B = 1 one thread
# per front leaves the GPU idle (an H100 holds 132 SMs x 2048 threads); above it a thread per front, since a thread
# per row recomputes the chained sources' E for each of its entry's rows (up to 6x the 6x6 products).
ROW_GATHER_BELOW = 16384


def gather_rows(B: int, n_fronts: int, n_cols: int, n_rows: int) -> int:
    """The gather's ``n_rows`` argument: the widest front's size (a thread per row) while ``B x fronts x
    columns`` is below ``ROW_GATHER_BELOW``, else 0 (a thread per front)."""
    return n_rows if B * n_fronts * n_cols < ROW_GATHER_BELOW else 0


def gather_runs(schedule) -> list[tuple[int, int, int]]:
    """Per launch, ``(first, fronts, rows)`` of its gather: the launch's fronts are ``group_fronts[first ..
    first + fronts]`` (the groups' CSR order), ``rows`` the widest one's size ``n_e + n_s``."""
    starts = np.cumsum([0] + [len(g) for g in schedule.groups])
    out = []
    for launch in schedule.launches:
        members = [f for g in launch for f in schedule.groups[g]]
        out.append((int(starts[launch[0]]), len(members), max(sum(schedule.front_shapes[f]) for f in members)))
    return out


def chain_sources(plan, schedule, source_index: dict) -> list[int]:
    """Per front, the table source of the message its previous chain link sends (fused; -1: none)."""
    out = [-1] * len(plan.fronts)
    if schedule.kind != "fused":
        return out
    producer = plan.source_producer
    for chain in schedule.groups:
        for below, f in itertools.pairwise(chain):
            out[f] = next(source_index[s] for s in plan.fronts[f].sources if producer.get(s) == below)
    return out


class BlockDriver(Driver):
    """See the module docstring.

    Attributes:
        budget: Shared memory per block the tile kernels may use.
        layouts: ``(n_e, n_s)`` -> ``TileLayout`` (plain or split factor) under the budget.
    """

    def __init__(self, fa, specialize: bool, host_tables: dict, provenance, *, plan, source_index: dict,
                 shared_memory_budget: int | None = None):
        super().__init__(fa)
        sched, dev = fa.schedule, fa.device
        self.specialize = specialize
        self.budget = tile_budget(dev, shared_memory_budget)
        self.layouts = sched.tile_layouts(self.budget)
        chain_src = chain_sources(plan, sched, source_index)
        skip = np.zeros(max(len(source_index), 1), np.int32)
        skip[[s for s in chain_src if s >= 0]] = 1  # in-chain messages: added by the block, not the gather
        self.chain_src = wp.array(np.asarray(chain_src, np.int32), dtype=wp.int32, device=dev)
        shapes = sorted(self.layouts)  # a front's class: its (n_e, n_s) among them (the module's dispatch)
        self.front_class = wp.array(np.asarray([shapes.index(sh) for sh in sched.front_shapes], np.int32), dtype=wp.int32, device=dev)
        self.skip = wp.array(skip, dtype=wp.int32, device=dev)
        self.gathers = gather_runs(sched)
        self.file = block.block_module(sched, self.layouts, provenance, host_tables if specialize else None,
                                        chain_src if specialize else None)
        self.files = [self.file]

    @property
    def tile_block_dim(self) -> int:
        return 1 if self.fa.device.is_cpu else self.fa.schedule.block_dim

    def _tile_kernels(self, launch_index: int, launch) -> list:
        sched = self.fa.schedule
        out = []
        for key, first, count in sched.tile_runs(launch):
            name = block.kernel_name(key, launch_index if self.specialize else None)
            out.append((getattr(self.file.module, name), key, first, count))
        return out

    def run(self, inject, rhs_in, cols, refactor: bool, down: bool) -> None:
        fa = self.fa
        fused = fa.schedule.kind == "fused"
        split, n_cols = column_axis(cols, refactor)
        for li, launch in enumerate(fa.schedule.launches):
            first, n_fronts, widest = self.gathers[li]
            n_rows = gather_rows(fa.B, n_fronts, n_cols, widest)
            wp.launch(thread.gather_kernel, dim=fa.B * max(n_rows, 1) * n_fronts * n_cols, block_dim=fa.front_block_dim, device=fa.device,
                      inputs=[fa.tables, fa.work, fa.X, fa.S, inject, rhs_in, fa.group_fronts, self.skip, first, n_fronts, n_rows,
                              int(refactor), cols, split])
            for kernel, _, first, count in self._tile_kernels(li, launch):
                if self.specialize:
                    inputs = ([fa.tables, fa.work, fa.X, fa.S, inject, rhs_in, fa.flags] if fused else [fa.work, fa.flags])
                    inputs += [int(refactor), cols]
                else:
                    inputs = ([fa.tables, fa.work, fa.X, fa.S, inject, rhs_in, fa.flags, self.chain_src, self.front_class,
                               fa.group_start] if fused else [fa.tables, fa.work, fa.flags])
                    inputs += [fa.group_fronts, first, int(refactor), cols]
                wp.launch_tiled(kernel, dim=(fa.B, count), block_dim=self.tile_block_dim, device=fa.device, inputs=inputs)
        if down:
            down_sweep(self.fa, cols)

    def tile_kernels(self) -> list:
        """The tile kernels, each once."""
        found = {}
        for li, launch in enumerate(self.fa.schedule.launches):
            for kernel, *_ in self._tile_kernels(li, launch):
                found.setdefault(kernel.key, kernel)
        return [found[k] for k in sorted(found)]

    def kernels(self, cuda: bool | None = None) -> list:
        return [thread.gather_kernel, *self.tile_kernels(), thread.down_kernel]

    def report(self) -> dict:
        """The budget and the shared memory per block Warp's code generator counted for the tile kernels."""
        found = [modules.shared_bytes(k, self.fa.device, self.block_dim_of(k.module)) for k in self.tile_kernels()]
        return {"shared_memory_budget": self.budget,
                "shared_memory_bytes_per_block_compiled": None if None in found or not found else max(found)}
