"""LANES workers, table-driven (``Schedule.instance_blocks``): ``codegen.lanes`` kernels, one launch per solve."""

from __future__ import annotations

import warp as wp

from ...codegen import lanes
from .base import Driver


def runs_cooperative(fa, cooperative: bool | None, cuda: bool | None = None) -> bool:
    """Whether a LANES launch runs the barrier driver: ``cooperative`` where given, else on CUDA (the
    solver's device, or with ``cuda`` a CUDA device / the CPU)."""
    if cooperative is not None:
        return bool(cooperative)
    return (not fa.device.is_cpu) if cuda is None else bool(cuda)


def lanes_dims(fa, cooperative: bool | None) -> tuple[int, int, bool]:
    """``(dim, block_dim, cooperative)`` of a LANES launch: ``ceil(B / k)`` blocks of ``k x width`` threads
    for the barrier driver (``cooperative``, default on CUDA), else one task per block."""
    blocks = -(-fa.B // fa.schedule.k)
    cooperative = runs_cooperative(fa, cooperative)
    block = fa.schedule.block_dim
    return (blocks * block, block, True) if cooperative else (blocks, 1, False)


class LanesDriver(Driver):
    """One cooperative block per ``k`` instances, a lane per front of the widest level, a barrier per
    level (CUDA); on the CPU the sequential driver runs the lanes of each level in order.

    Attributes:
        cooperative: ``None`` (default: the barrier driver on CUDA, the sequential one on the CPU), or
            ``True``/``False`` to force one (``True`` on the CPU runs the barrier program on Warp's
            cooperative CPU blocks when ``wp.config.enable_cpu_blocks`` is set).
    """

    cooperative = None

    def run(self, inject, rhs_in, cols, refactor: bool, down: bool) -> None:
        fa = self.fa
        dim, block_dim, cooperative = lanes_dims(fa, self.cooperative)
        kernel = lanes.lanes_kernel if cooperative else lanes.lanes_kernel_sequential
        wp.launch(kernel, dim=dim, block_dim=block_dim, device=fa.device,
                  inputs=[fa.tables, fa.work, fa.flags, fa.X, fa.S, inject, rhs_in, fa.level_start, fa.group_start,
                          fa.group_fronts, fa.schedule.k, fa.schedule.block_dim, int(refactor), cols])

    def kernels(self, cuda: bool | None = None) -> list:
        return [lanes.lanes_kernel if runs_cooperative(self.fa, self.cooperative, cuda) else lanes.lanes_kernel_sequential]

    def block_dim_of(self, module, cuda: bool | None = None):
        """The table-driven module is shared by every plan and launched at this schedule's block."""
        if not self.on_cuda(cuda):
            return 1
        return self.fa.schedule.block_dim if module is lanes.lanes_kernel.module else None
