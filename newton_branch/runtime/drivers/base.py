"""What every driver launches with (``FrontArrays``) and what it offers the solver (``Driver``)."""

from __future__ import annotations

from dataclasses import dataclass

from ...schedule import FRONT_BLOCK_DIM, Worker


@dataclass
class FrontArrays:
    """The device arrays and tables every front kernel reads.

    Attributes:
        schedule: The ``br.Schedule``.
        device: The Warp device.
        B: Instances.
        tables: ``codegen.fronts.FrontTables`` of the plan.
        work: ``(B, words)`` float32 workspace (instance-minor).
        flags: ``(B, n_fronts)`` int32 pivot flags.
        X, S: ``(B, T, n_bodies)`` frame changes and ``(B, T, n_dofs)`` motion subspaces.
        group_start, group_fronts: The schedule's groups as a CSR table (``group_fronts[group_start[g] ..]``).
        level_start: LANES: the first group of every level (and the group count at the end).
    """

    schedule: object
    device: object
    B: int
    tables: object
    work: object
    flags: object
    X: object
    S: object
    group_start: object
    group_fronts: object
    level_start: object = None

    @property
    def front_block_dim(self) -> int:
        """Threads per block of the THREAD front launches (1 on the CPU; LANES: its cooperative block)."""
        if self.device.is_cpu:
            return 1
        return self.schedule.block_dim if self.schedule.worker is Worker.LANES else FRONT_BLOCK_DIM


class Driver:
    """Launches a plan's fronts under one worker kind (see the package docstring).

    Attributes:
        one_column: Whether a sweep carries one right-hand-side column (plan-specialised serial and
            instance-blocks kernels), else a ``fronts.Columns`` tile of them.
        factors_with_rhs: Whether a refactoring run also takes injected right-hand sides (the table-driven
            kernels; the plan-specialised step kernel sweeps the problem's own ``g`` only).
        files: The ``GeneratedFile`` of every module generated for the fronts.
    """

    one_column = False
    factors_with_rhs = True

    def __init__(self, fa: FrontArrays):
        self.fa = fa
        self.files = []

    def run(self, inject, rhs_in, cols, refactor: bool, down: bool) -> None:
        raise NotImplementedError

    def kernels(self, cuda: bool | None = None) -> list:
        """The front kernels this driver launches (with ``cuda``: would launch on CUDA or the CPU)."""
        raise NotImplementedError

    def block_dim_of(self, module, cuda: bool | None = None):
        """The block size ``module`` is launched at (its hash depends on it): 1 on the CPU, else
        ``None`` (the module's own ``block_dim`` option, which its launches pass too). ``cuda``: the
        answer for a CUDA device (``True``) or the CPU (``False``) instead of the solver's own device
        (``bench/prebuild.py`` records on the CPU what CUDA will load)."""
        return None if self.on_cuda(cuda) else 1

    def on_cuda(self, cuda: bool | None = None) -> bool:
        return self.fa.device.is_cuda if cuda is None else bool(cuda)

    def report(self) -> dict:
        """Driver-specific keys of ``Solver.report()``."""
        return {}
