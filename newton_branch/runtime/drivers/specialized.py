"""Plan-specialised THREAD and LANES kernels (``br.compile(specialize=True)`` with ``Schedule.serial`` or
``Schedule.instance_blocks``): ``codegen.specialized`` generates one module per plan with two kernels,
``step_kernel`` (assemble, factor, up, down) and ``resolve_kernel`` (right-hand sides only, on the
stored factors), each sweeping one right-hand-side column."""

from __future__ import annotations

import warp as wp

from ...codegen import specialized
from .base import Driver
from .lanes import lanes_dims


class SpecializedDriver(Driver):
    """One launch per solve; instance blocks as in ``LanesDriver`` (``cooperative`` likewise)."""

    one_column = True
    cooperative = None

    def __init__(self, fa, host_tables: dict, provenance):
        super().__init__(fa)
        sched = fa.schedule
        self.lanes = sched.worker == "LANES"
        if self.lanes:
            levels = [[sched.groups[g][0] for g in launch] for launch in sched.launches]
            self.file = specialized.lanes_module(host_tables, levels, sched.k, sched.block_dim, provenance)
        else:
            self.file = specialized.serial_module(host_tables, sched.groups[0], provenance)
        self.files = [self.file]

    def _suffix(self) -> str:
        return "" if not self.lanes or lanes_dims(self.fa, self.cooperative)[2] else "_sequential"

    def run(self, inject, rhs_in, cols, refactor: bool, down: bool) -> None:
        fa = self.fa
        dim, block_dim = fa.B, fa.front_block_dim
        if self.lanes:
            dim, block_dim, _ = lanes_dims(fa, self.cooperative)
        kernel = getattr(self.file.module, ("step_kernel" if refactor else "resolve_kernel") + self._suffix())
        inputs = [fa.work, fa.X, fa.S] + ([fa.flags] if refactor else [inject, rhs_in])
        wp.launch(kernel, dim=dim, block_dim=block_dim, device=fa.device, inputs=inputs)

    def kernels(self) -> list:
        suffix = self._suffix()
        return [getattr(self.file.module, "step_kernel" + suffix), getattr(self.file.module, "resolve_kernel" + suffix)]
