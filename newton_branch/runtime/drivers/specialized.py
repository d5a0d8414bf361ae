"""Plan-specialised THREAD and LANES kernels (``br.compile(specialize=True)`` with ``Schedule.serial`` or
``Schedule.instance_blocks``): ``codegen.specialized`` generates one module per plan and kernel,
``step_kernel`` (assemble, factor, up, down) and ``resolve_kernel`` (right-hand sides only, on the
stored factors; serial: a thread per instance and right-hand-side column of a tile, instance blocks: one column
per sweep); instance blocks have a CUDA (barrier) and a CPU (sequential) variant of each. A module is generated and compiled when first needed: a solver that only
steps (an LM loop) never compiles the resolve kernel, and a device never compiles the other's variant."""

from __future__ import annotations

import warp as wp

from ...codegen import specialized
from ...schedule import Worker
from .base import Driver
from .lanes import lanes_dims, runs_cooperative


class SpecializedDriver(Driver):
    """One launch per solve; instance blocks as in ``LanesDriver`` (``cooperative`` likewise). The serial
    resolve kernel takes a tile of columns (a thread per instance and column); instance blocks sweep one."""

    cooperative = None
    factors_with_rhs = False  # the step kernel takes no injected right-hand side

    def __init__(self, fa, host_tables: dict, provenance):
        super().__init__(fa)
        sched = fa.schedule
        self.lanes = sched.worker is Worker.LANES
        self.one_column = self.lanes
        self._host, self._provenance = host_tables, provenance
        self._files = {}  # (kind, barrier) -> GeneratedFile
        self.file = self._file("step", self._barrier())  # step() and factor(): generated now, loaded by br.compile

    def _barrier(self, cuda: bool | None = None) -> bool:
        """Whether the instance-blocks barrier variant runs (``lanes.runs_cooperative``) on the solver's
        device (or, with ``cuda``, on CUDA / the CPU); ``False`` for serial."""
        return self.lanes and runs_cooperative(self.fa, self.cooperative, cuda)

    def _file(self, kind: str, barrier: bool):
        key = (kind, barrier)
        if key not in self._files:
            self._files[key] = specialized.module(self._host, self.fa.schedule, self._provenance, kind, barrier)
            self.files = list(self._files.values())
        return self._files[key]

    def _kernel(self, kind: str, barrier: bool):
        suffix = "" if not self.lanes or barrier else "_sequential"
        return getattr(self._file(kind, barrier).module, f"{kind}_kernel{suffix}")

    def run(self, inject, rhs_in, cols, refactor: bool, down: bool) -> None:
        fa = self.fa
        dim, block_dim = fa.B, fa.front_block_dim
        if self.lanes:
            dim, block_dim, _ = lanes_dims(fa, self.cooperative)
        kernel = self._kernel("step" if refactor else "resolve", self._barrier())
        inputs = [fa.work, fa.X, fa.S] + ([fa.flags] if refactor else [inject, rhs_in])
        if not refactor and not self.lanes:  # the column axis: (instance, column)
            dim = (fa.B, cols.n)
            inputs += [cols.dr, cols.ds, cols.first, cols.width, cols.active]
        wp.launch(kernel, dim=dim, block_dim=block_dim, device=fa.device, inputs=inputs)

    def kernels(self, cuda: bool | None = None) -> list:
        """The kernels generated so far for this device (with ``cuda``: for CUDA or the CPU; the step
        kernel always, the resolve kernel once ``solve()`` ran)."""
        barrier = self._barrier(cuda)
        kinds = [kind for kind in specialized.KINDS if kind == "step" or ("resolve", self._barrier()) in self._files]
        return [self._kernel(kind, barrier) for kind in kinds]
