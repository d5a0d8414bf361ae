"""``br.compile``: lower a plan under a schedule to Warp kernels, and the compiled solver.

The solver owns one float32 workspace row per instance (``codegen.tables.Workspace``) and a
per-instance, per-front pivot flag. After ``compile`` nothing is allocated and nothing synchronizes,
so ``linearize()``, ``factor()`` and ``step()`` are capturable with ``wp.ScopedCapture``.
"""

from __future__ import annotations

import itertools
import os
import time
from dataclasses import dataclass

import numpy as np
import warp as wp

from .blocksets import TangentSet, as_slice
from .codegen import blocks, coefficients, fronts, lanes, linearize, specialized, tables
from .dofrows import DofRows
from .problem import value_layouts
from .schedule import CPU_TILE_ARENA_BYTES, FRONT_BLOCK_DIM, SPECIALIZED_KINDS, Schedule
from .symbolic import block_term_sources
from .terms import Damping, PerInstance, Quadratic, Residual, value_type_shape
from .units import format_bytes


def compile(plan, schedule: Schedule, device=None, specialize: bool = False, columns: int = 1,  # noqa: A001 - the paper's name
            shared_memory_budget: int | None = None, resolve: bool = True, rhs_tile: int = 1) -> "Solver":
    """Generate and load the kernels of ``plan`` under ``schedule`` on ``device``.

    Args:
        plan: A ``Plan`` from ``br.plan``.
        schedule: A ``br.Schedule`` built from that plan.
        device: Warp device (default: Warp's default device).
        specialize: For the serial, instance-blocks, cooperative and fused schedules, one kernel per
            (plan, launch) with literal offsets (``codegen.specialized``, ``codegen.blocks``; serial
            passes messages in registers); otherwise the table-driven kernels shared by every plan.
        columns: The most right-hand sides per instance one ``solve(..., columns=k)`` takes; their
            solutions are kept side by side (``B x columns`` solution vectors, allocated here).
        shared_memory_budget: Bytes of shared memory per block the tile schedules (cooperative,
            fused) may use; a class whose plain tile factor exceeds it runs as a split factor.
            Default: the device's opt-in maximum per block on CUDA, Warp's 256 KiB arena on the CPU;
            a larger value is refused.
        resolve: Recover the substituted twists in every downward sweep (eq. 6, ``x = X x_parent +
            S u``; read with ``Step.twists``). ``False`` builds a *dofs-only* solver: the recoveries
            are dropped from every kernel variant, only the unknowns' solutions (``Step.dofs``,
            ``solve(..., dofs=br.DofRows(...))``) are computed. Only for plans with no twist block
            as a front column (eliminated or separator): the dense and frames orders.
        rhs_tile: Right-hand-side columns one sweep of a multi-column ``solve`` carries through the
            stored factors (1..``columns``): each front's factors are read once per tile of columns
            (the tile schedules hold them in shared memory across the tile), and the workspace
            keeps ``rhs_tile`` right-hand-side and solution slabs per instance. Not with the
            plan-specialised serial and instance-blocks kernels (one column per sweep).

    Raises:
        ValueError: If the schedule was built for another plan, the device cannot hold the
            workspace, a front class fits the shared-memory budget in no way (tile schedules), or
            ``resolve=False`` for a plan with a twist as a front column; all before any launch.
        NotImplementedError: For ``specialize=True`` with the levels or paths schedule, or
            ``rhs_tile > 1`` with the plan-specialised serial or instance-blocks kernels.
    """
    if specialize and getattr(schedule, "kind", None) not in SPECIALIZED_KINDS:
        raise NotImplementedError(
            f"br.compile: specialize=True is available for the {', '.join(SPECIALIZED_KINDS)} schedules; the "
            f"{getattr(schedule, 'kind', schedule)!r} schedule runs the table-driven kernels (specialize=False)"
        )
    if not isinstance(columns, (int, np.integer)) or columns < 1:
        raise ValueError(f"br.compile: columns must be a positive int (right-hand sides per instance), got {columns!r}")
    if shared_memory_budget is not None and (isinstance(shared_memory_budget, bool)
                                             or not isinstance(shared_memory_budget, (int, np.integer)) or shared_memory_budget < 1):
        raise ValueError(f"br.compile: shared_memory_budget must be a positive int (bytes per block), got {shared_memory_budget!r}")
    if not isinstance(resolve, (bool, np.bool_)):
        raise ValueError(f"br.compile: resolve must be a bool (False: a dofs-only solver without twist recoveries), got {resolve!r}")
    if isinstance(rhs_tile, bool) or not isinstance(rhs_tile, (int, np.integer)) or not 1 <= rhs_tile <= columns:
        raise ValueError(f"br.compile: rhs_tile={rhs_tile!r}; columns per right-hand-side tile must be an int in 1..columns ({columns})")
    if rhs_tile > 1 and specialize and getattr(schedule, "kind", None) in ("serial", "instance_blocks"):
        raise NotImplementedError(
            f"br.compile: rhs_tile={rhs_tile} with the plan-specialised {schedule.kind} kernels (one column per sweep); use "
            f"specialize=False, or a tile schedule (cooperative, fused), whose specialised kernels take column tiles")
    return Solver(plan, schedule, device, specialize=specialize, columns=int(columns), shared_memory_budget=shared_memory_budget,
                  resolve=bool(resolve), rhs_tile=int(rhs_tile))


@dataclass
class _Launch:
    kernel: object
    dim: tuple
    inputs: list


class Solver:
    """A compiled (plan, schedule). See ``br.compile``.

    Attributes:
        plan, schedule: What it was compiled from.
        device: The Warp device.
        work: ``(B, words)`` float32 workspace (fronts, right-hand sides, slots, solutions).
        flags: ``(B, n_fronts)`` int32, 1 where a front's pivot was not positive in the last factor.
        specialized: Whether the fronts run in plan-specialised kernels.
        resolve: Whether the downward sweeps recover the substituted twists (``False``: dofs-only).
        compile_seconds: Wall time of kernel generation and loading (``load_seconds`` of it loading
            Warp modules: compiled cold, or read from Warp's kernel cache warm).
    """

    def __init__(self, plan, schedule: Schedule, device=None, specialize: bool = False, columns: int = 1,
                 shared_memory_budget: int | None = None, resolve: bool = True, rhs_tile: int = 1):
        if not isinstance(schedule, Schedule):
            raise TypeError(f"br.compile: schedule must come from br.Schedule.serial/levels/paths/instance_blocks/cooperative/fused, "
                            f"got {type(schedule).__name__}")
        if schedule.plan_id != id(plan) or schedule.n_fronts != len(plan.fronts):
            raise ValueError(
                f"br.compile: the {schedule.kind} schedule names fronts of another plan ({schedule.n_fronts} fronts); "
                f"build it from this plan with br.Schedule.{schedule.kind}(plan)"
            )
        if not resolve:
            _check_dofs_only(plan)
        t0 = time.perf_counter()
        self.plan, self.schedule = plan, schedule
        self.resolve = bool(resolve)
        self.device = wp.get_device(device)
        # threads per block of the front launches: LANES blocks are k x width, the front modules' own otherwise;
        # BLOCK schedules launch their tiles at their own block and the THREAD gather and down kernels at the fronts'
        self._lanes = schedule.worker == "LANES"
        self._tiles = schedule.worker == "BLOCK"
        cpu = self.device.is_cpu
        self._front_block_dim = 1 if cpu else (schedule.block_dim if self._lanes else FRONT_BLOCK_DIM)
        self._tile_block_dim = (1 if cpu else schedule.block_dim) if self._tiles else None
        self.shared_memory_budget = self._budget(shared_memory_budget) if self._tiles else None
        self._tile_layouts = schedule.tile_layouts(self.shared_memory_budget) if self._tiles else {}
        sym = plan.symbolic
        self.B = B = sym.instances
        self.workspace = ws = tables.workspace_layout(plan)
        self.columns = columns
        self.rhs_tile = rhs_tile
        n_solution = ws.words - ws.solution
        # columns 1 .. rhs_tile - 1 of a sweep: their own [right-hand sides | solutions] slab after the row's words
        self._column_slab = (ws.slots - ws.rhs) + n_solution
        self._words = ws.words + (rhs_tile - 1) * self._column_slab
        need = B * self._words * 4 + B * len(plan.fronts) * 4 + (B * columns * n_solution * 4 if columns > 1 else 0)
        free = _free_memory(self.device)
        if free is not None and need > free:
            raise ValueError(
                f"br.compile: the workspace needs {format_bytes(need)} ({format_bytes(self._words * 4)} per instance x {B}) "
                f"but {self.device} has {format_bytes(free)} free; use fewer instances or a plan with less storage"
            )
        self._twists = next((r.set for r in sym.ranges.values() if r.set.kind == "twist"), None)
        self._tangents = next((r.set for r in sym.ranges.values() if r.set.kind == "tangent"), None)
        host, self._source_index = tables.build_tables(plan, ws, resolve=self.resolve)
        self.tables = fronts.FrontTables()
        for name, arr in host.items():
            setattr(self.tables, name, arr if name == "has_x" else wp.array(arr, dtype=wp.int32, device=self.device))
        starts, members = [0], []
        for g in schedule.groups:
            members.extend(g)
            starts.append(len(members))
        self._group_start = wp.array(np.asarray(starts, np.int32), dtype=wp.int32, device=self.device)
        self._group_fronts = wp.array(np.asarray(members, np.int32), dtype=wp.int32, device=self.device)
        self._level_start = None  # first group of each level, LANES only (its table-driven kernel walks the levels)
        if self._lanes:
            level_start = [launch[0] for launch in schedule.launches] + [len(schedule.groups)]
            self._level_start = wp.array(np.asarray(level_start, np.int32), dtype=wp.int32, device=self.device)
        self.specialized = bool(specialize)
        self.generated = {}
        self._special = None
        if self.specialized and self._lanes:
            levels = [[schedule.groups[g][0] for g in launch] for launch in schedule.launches]
            self._special, self.generated["fronts_lanes_specialized"] = specialized.lanes_module(
                host, levels, schedule.k, schedule.block_dim)
        elif self.specialized and not self._tiles:
            self._special, self.generated["fronts_serial_specialized"] = specialized.serial_module(host, schedule.groups[0])
        self._blocks = None  # the BLOCK module (its tile kernels), its in-chain message table and gather skips
        if self._tiles:
            chain_src = self._chain_sources(plan, schedule)
            skip = np.zeros(max(len(self._source_index), 1), np.int32)
            skip[[s for s in chain_src if s >= 0]] = 1
            self._chain_src = wp.array(np.asarray(chain_src, np.int32), dtype=wp.int32, device=self.device)
            shapes = sorted(self._tile_layouts)  # a front's class: its (n_e, n_s) among them (the module's dispatch)
            self._front_class = wp.array(np.asarray([shapes.index(sh) for sh in schedule.front_shapes], np.int32),
                                         dtype=wp.int32, device=self.device)
            self._skip = wp.array(skip, dtype=wp.int32, device=self.device)
            key = f"fronts_{schedule.kind}" + ("_specialized" if self.specialized else "")
            self._blocks, self.generated[key] = blocks.block_module(
                schedule, self._tile_layouts, host if self.specialized else None, chain_src if self.specialized else None)
        self.work = _instance_minor((B, self._words), wp.float32, self.device)
        self._column_tiles = {}  # (columns in the sweep, first column, width) -> fronts.Columns
        self._one_column = self._columns(1, 0, 0)  # factor() and step(): column 0, nothing injected
        self.flags = _instance_minor((B, len(plan.fronts)), wp.int32, self.device)
        # multi-column solves: column c's solution region is copied to [c * n_solution, (c + 1) * n_solution)
        self._column_solutions = _instance_minor((B, columns * n_solution), wp.float32, self.device) if columns > 1 else None
        self._S, self._X = self._factor_arrays()
        self._no_inject = wp.full(max(len(self._source_index), 1), -1, dtype=wp.int32, device=self.device)
        self._no_rhs = wp.zeros((1, 1), dtype=wp.float32, device=self.device)
        self._injections = {}
        self._row_buffers, self._all_active = {}, {}  # DofRows solves: right-hand sides per (columns, width); all-active counts
        # per residual term its own kernel, dim and inputs (linearize() launches them fused) and signature
        self._residual_terms, self._residual_signatures = [], []
        self._residual_launches, self._coefficient_launches = [], []
        self._bind_terms()
        self._fuse_residuals()
        self._dof_table = self._build_dof_table()
        self._decrement_table = self._build_decrement_table()
        self._twist_table = self._build_twist_table()
        self._dof_rhs_table = None  # DofRows solves: where dof k of u lies in a column of injected values (on first use)
        self.module_loads = self._load_modules()
        self.load_seconds = sum(m["seconds"] for m in self.module_loads)
        self.compile_seconds = time.perf_counter() - t0

    # -- public --------------------------------------------------------------------------------
    def linearize(self):
        """Evaluate every residual term into its slots (``J~^T J~``, ``J~^T r~``, ``r~``): one launch of
        the fused kernel over all terms (none without residual terms)."""
        for launch in self._residual_launches:  # at most one
            wp.launch(launch.kernel, dim=launch.dim, inputs=launch.inputs, device=self.device)

    def factor(self):
        """Gather the by-reference coefficients, then assemble, factor and sweep up every front."""
        self._coefficients()
        if self.schedule.one_launch:  # the serial schedule's fused kernel also solves
            self._fused(self._no_inject, self._no_rhs, refactor=True)
        else:
            self._up(self._no_inject, self._no_rhs)

    def step(self) -> "Step":
        """Factor and solve: the Gauss-Newton/LM step ``z = -H^-1 g`` over the unknowns."""
        self._coefficients()
        if self.schedule.one_launch:
            self._fused(self._no_inject, self._no_rhs, refactor=True)
        else:
            self._up(self._no_inject, self._no_rhs)
            self._down()
        return Step(self)

    def solve(self, rhs, on, columns: int | None = None, *, dofs: DofRows | None = None, active_columns=None) -> "Step":
        """Solve with the current factorization and ``g + A^T v``: the response operator.

        The solution of column ``c`` is ``z_c = -H^-1 (g + A^T v_c)`` (``g = 0`` without residual
        terms), so ``rhs=br.DofRows(J, rows, scale=-1.0), on=u`` gives ``z_c = H^-1 J_c^T``.

        Args:
            rhs: ``v``: either a float32 ``wp.array`` (by reference) with ``B x columns x
                (coordinates of on)`` values: instance-major, then column, then the blocks of ``on``
                frame-major, block by block (e.g. ``(B, n_bodies)`` of ``wp.spatial_vector`` for
                twists, one column); or a ``br.DofRows`` on the tangents (``on`` must be ``u``):
                column ``c`` of instance ``b`` is ``scale * rhs.array[b, rhs.rows[b, c], :]``
                (``n_dofs x frames`` values, frame-major), ``K = rhs.rows.shape[1]`` columns,
                gathered on the device.
            on: The blocks ``v`` lives on (twists ``x``, tangents ``u``, free blocks, or a slice); each
                needs a term with a slot exactly on it (``br.quadratic``, ``br.damping``, ...).
            dofs: With a ``DofRows`` ``rhs``: where to write the solutions, ``dofs.scale * z_c`` on
                the dofs of ``u`` into ``dofs.array[b, dofs.rows[b, c], :]`` (same ``K``).
            active_columns: With a ``DofRows`` ``rhs``: int32 ``wp.array`` of shape ``(B,)`` (by
                reference): instance ``b`` reads and writes only its columns ``c < active_columns[b]``;
                the rows of the others are neither read nor written and may hold anything (e.g.
                ``-1``). Default: all ``K``. Every column is still swept (the count is not read on
                the host), inactive ones with ``v_c = 0``.
            columns: Right-hand sides per instance, at most the ``columns`` the solver was compiled
                with (default 1; with a ``DofRows`` ``rhs``: its ``K``, which it must equal). Every
                ``rhs_tile`` of them take one upward and downward sweep over the stored factors.

        Returns:
            A ``Step``; for ``columns > 1`` its reads have a column axis after the instance axis.

        Raises:
            ValueError: For blocks without such a term, a wrongly sized ``rhs``, more columns
                than compiled, or ``DofRows`` / ``active_columns`` of another shape, dtype or device.
            TypeError: For ``dofs`` that is not a ``br.DofRows``.

        After the first call with given shapes nothing is allocated and nothing synchronizes
        (capturable with ``wp.ScopedCapture``).
        """
        if isinstance(rhs, DofRows):
            rhs_in, width, columns, active = self._rows_rhs(rhs, on, dofs, active_columns, columns)
        else:
            if dofs is not None or active_columns is not None:
                raise ValueError("Solver.solve: dofs= and active_columns= go with rhs=br.DofRows(...) (rows of a dof array)")
            columns = 1 if columns is None else columns
            self._check_columns(columns)
            width = self._injection(on, 0)[1]
            rhs_in = coefficients.as_instance_rows(rhs, self.B, columns * width, self.device, "Solver.solve: rhs")
            if rhs_in.shape[0] != self.B:
                raise ValueError(f"Solver.solve: rhs must hold {columns} x {width} values for each of the {self.B} instances")
        n = self.workspace.words - self.workspace.solution
        one_column = self._special is not None and not self._tiles  # specialised serial / instance_blocks kernels
        for c0 in range(0, columns, 1 if one_column else self.rhs_tile):
            if one_column:  # column c0's injected values start c0 * width words into a row
                k, inject, cols = 1, self._injection(on, c0 * width)[0], None
            else:  # column c of the sweep reads its values (c0 + c) * width words into a row
                k = min(self.rhs_tile, columns - c0)
                inject, cols = self._injection(on, 0)[0], self._columns(k, c0, width)
            if self.schedule.one_launch:
                self._fused(inject, rhs_in, refactor=False, cols=cols)
            else:
                self._up(inject, rhs_in, refactor=False, cols=cols)
                self._down(cols)
            if columns > 1:
                for c in range(k):
                    wp.launch(_copy_solution, dim=(self.B, n), device=self.device,
                              inputs=[self.work, self.workspace.solution + self._column_shift(c)[1], self._column_solutions, (c0 + c) * n])
        if dofs is not None:
            self._write_rows(dofs, columns, active)
        return Step(self, columns if columns > 1 else None)

    def _check_columns(self, columns):
        if not isinstance(columns, (int, np.integer)) or not 1 <= columns <= self.columns:
            raise ValueError(f"Solver.solve: columns={columns!r}; this solver was compiled for 1..{self.columns} columns "
                             f"(pass columns= to br.compile for more)")

    def _rows_rhs(self, rhs: DofRows, on, dofs, active_columns, columns):
        """Validate a ``DofRows`` solve and gather its right-hand sides into the injected layout of
        ``solve(rhs=..., on=u, columns=K)``: returns ``(rhs_in, width, K, active)``."""
        u = self._tangents
        if u is None or on is not u:
            raise ValueError("Solver.solve: rhs=br.DofRows(...) lives on the tangents; pass on= the tangent set u the problem was built on")
        K = rhs.columns
        if columns is not None and columns != K:
            raise ValueError(f"Solver.solve: columns={columns!r} but rhs.rows selects {K} columns per instance; omit columns=")
        self._check_columns(K)
        n = u.n_frames * u.robot.n_dofs
        self._check_rows(rhs, "rhs", n)
        if dofs is not None:
            if not isinstance(dofs, DofRows):
                raise TypeError(f"Solver.solve: dofs must be a br.DofRows (rows of a dof array to write), got {type(dofs).__name__}")
            self._check_rows(dofs, "dofs", n)
            if dofs.columns != K:
                raise ValueError(f"Solver.solve: dofs.rows selects {dofs.columns} columns per instance but rhs.rows {K}; they must match")
        if active_columns is None:
            if K not in self._all_active:
                self._all_active[K] = wp.full(self.B, K, dtype=wp.int32, device=self.device)
            active = self._all_active[K]
        else:
            if (not isinstance(active_columns, wp.array) or active_columns.dtype != wp.int32
                    or tuple(active_columns.shape) != (self.B,)):
                got = (f"{wp.types.type_repr(active_columns.dtype)} of shape {tuple(active_columns.shape)}"
                       if isinstance(active_columns, wp.array) else type(active_columns).__name__)
                raise ValueError(f"Solver.solve: active_columns must be an int32 wp.array of shape ({self.B},) "
                                 f"(active columns per instance), got {got}")
            if str(active_columns.device) != str(self.device):
                raise ValueError(f"Solver.solve: active_columns is on {active_columns.device}, the solver on {self.device}; move it with .to()")
            active = active_columns
        width = self._injection(on, 0)[1]
        if self._dof_rhs_table is None:
            self._dof_rhs_table = self._build_dof_rhs_table()
        key = (K, width)
        if key not in self._row_buffers:
            self._row_buffers[key] = wp.zeros((self.B, K * width), dtype=wp.float32, device=self.device)
        rhs_in = self._row_buffers[key]
        wp.launch(_gather_rows, dim=(self.B, K, n), device=self.device,
                  inputs=[rhs.array, rhs.rows, rhs.scale, active, self._dof_rhs_table, width, rhs_in])
        return rhs_in, width, K, active

    def _check_rows(self, rows: DofRows, what: str, n: int):
        if rows.instances != self.B or rows.width != n:
            raise ValueError(f"Solver.solve: {what}.array must have shape ({self.B}, R, {n}) (R rows of the {n} dofs x frames "
                             f"of the tangents, frame-major), got {tuple(rows.array.shape)}")
        if str(rows.device) != str(self.device):
            raise ValueError(f"Solver.solve: {what} is on {rows.device}, the solver on {self.device}; move it with .to()")

    def _write_rows(self, dofs: DofRows, columns: int, active):
        """Scatter ``dofs.scale`` x the dofs of every active column's solution into ``dofs``' rows."""
        u = self._tangents
        n = u.n_frames * u.robot.n_dofs
        ws = self.workspace
        if columns > 1:  # from the column solutions, column c at c * n_solution words
            cols, first, stride = self._column_solutions, ws.solution, ws.words - ws.solution
        else:  # from the workspace itself (the table holds absolute words)
            cols, first, stride = self.work, 0, 0
        wp.launch(_scatter_rows, dim=(self.B, columns, n), device=self.device,
                  inputs=[cols, self._dof_table, first, stride, dofs.rows, active, dofs.scale, dofs.array])

    def failed(self) -> np.ndarray:
        """``(B, n_fronts)`` bool: fronts whose pivot was not positive in the last factorization."""
        return self.flags.numpy().astype(bool)

    def report(self) -> dict:
        return {
            "plan": self.plan.report().as_dict(),
            **self.schedule.report(cpu=self.device.is_cpu, shared_memory_budget=self.shared_memory_budget),
            "shared_memory_budget": self.shared_memory_budget,
            "shared_memory_bytes_per_block_compiled": self._compiled_shared_bytes(),
            "linearize_launches": len(self._residual_launches),
            "specialized": self.specialized,
            "resolve": self.resolve,
            "kernels": sorted(set(self._front_kernel_names())  # the kernels launched (generated texts: self.generated)
                              | {launch.kernel.key for launch in self._residual_launches + self._coefficient_launches}),
            "workspace_bytes_per_instance": self._words * 4,
            "workspace_bytes": self._words * 4 * self.B,
            "rhs_tile": self.rhs_tile,
            "device": str(self.device),
            "compile_seconds": self.compile_seconds,
            "load_seconds": self.load_seconds,
            "modules_compiled": sum(1 for m in self.module_loads if m["compiled"]),
            "modules_cached": sum(1 for m in self.module_loads if not m["compiled"]),
            "module_loads": self.module_loads,
        }

    # -- internals -----------------------------------------------------------------------------
    def _column_shift(self, c: int) -> tuple[int, int]:
        """Words from column 0's right-hand-side and solution regions to column ``c``'s in a sweep."""
        if c == 0:
            return 0, 0
        ws = self.workspace
        base = ws.words + (c - 1) * self._column_slab
        return base - ws.rhs, base + (ws.slots - ws.rhs) - ws.solution

    def _columns(self, n: int, first: int, width: int):
        """The ``fronts.Columns`` of a sweep of ``n`` columns from column ``first`` (cached: capturable)."""
        key = (n, first, width)
        if key not in self._column_tiles:
            cols = fronts.Columns()
            cols.n, cols.first, cols.width = n, first, width
            shifts = [self._column_shift(c) for c in range(n)]
            cols.dr = wp.array(np.asarray([d for d, _ in shifts], np.int32), dtype=wp.int32, device=self.device)
            cols.ds = wp.array(np.asarray([d for _, d in shifts], np.int32), dtype=wp.int32, device=self.device)
            self._column_tiles[key] = cols
        return self._column_tiles[key]

    def _up(self, inject, rhs_in, refactor: bool = True, cols=None):
        cols = cols if cols is not None else self._one_column
        if self._tiles:
            self._tile_up(inject, rhs_in, refactor, cols)
            return
        for launch in self.schedule.launches:
            wp.launch(fronts.up_kernel, dim=self.B * len(launch), block_dim=self._front_block_dim, device=self.device,
                      inputs=[self.tables, self.work, self.flags, self._X, self._S, inject, rhs_in, self._group_start,
                              self._group_fronts, launch[0], int(refactor), cols])

    def _tile_up(self, inject, rhs_in, refactor: bool, cols):
        """BLOCK upward phase: per launch the THREAD gather of its fronts, then one tile launch per
        kernel key (a block of ``threads`` per instance and group)."""
        for li, launch in enumerate(self.schedule.launches):
            wp.launch(fronts.gather_kernel, dim=self.B * len(launch), block_dim=self._front_block_dim, device=self.device,
                      inputs=[self.tables, self.work, self._X, self._S, inject, rhs_in, self._group_start, self._group_fronts,
                              self._skip, launch[0], int(refactor), cols])
            for key, first, count in self.schedule.tile_runs(launch):
                fused = self.schedule.kind == "fused"
                if self.specialized:
                    kernel = getattr(self._blocks, blocks.kernel_name(key, li))
                    inputs = ([self.tables, self.work, self._X, self._S, inject, rhs_in, self.flags] if fused
                              else [self.work, self.flags]) + [int(refactor), cols]
                else:
                    kernel = getattr(self._blocks, blocks.kernel_name(key))
                    inputs = ([self.tables, self.work, self._X, self._S, inject, rhs_in, self.flags, self._chain_src, self._front_class,
                               self._group_start] if fused else [self.tables, self.work, self.flags]) + [self._group_fronts, first, int(refactor), cols]
                wp.launch_tiled(kernel, dim=(self.B, count), block_dim=self._tile_block_dim, device=self.device, inputs=inputs)

    def _compiled_shared_bytes(self) -> int | None:
        """The most shared memory per block any tile kernel needs, as Warp's code generator counted it
        (its module metadata); None without tile kernels or where Warp's private metadata is missing."""
        if not self._tiles:
            return None
        try:
            from warp._src.codegen import cuda_kernel_forward_name

            found = []
            for kernel in self._front_kernels()[1:-1]:  # between the gather and the down kernels
                block_dim = self._module_block_dim(kernel.module) or kernel.module.options["block_dim"]  # as loaded
                module_exec = kernel.module.execs[(self.device.context, block_dim)]
                found.append(int(module_exec.meta[cuda_kernel_forward_name(kernel) + "_smem_bytes"]))
            return max(found)
        except Exception:  # noqa: BLE001 - a private Warp API; the estimate stays in shared_memory_bytes_per_block
            return None

    def _budget(self, requested: int | None) -> int:
        """Shared memory per block for the tile schedules: the device's (CUDA: opt-in maximum; CPU:
        Warp's arena, beyond which the process dies), or ``requested`` up to it."""
        limit = CPU_TILE_ARENA_BYTES if self.device.is_cpu else int(self.device.max_shared_memory_per_block)
        if requested is not None and requested > limit:
            raise ValueError(f"br.compile: shared_memory_budget={requested} B is more than {self.device} allows per block ({limit} B)")
        return limit if requested is None else int(requested)

    def _chain_sources(self, plan, schedule) -> list[int]:
        """Per front, the table source of the message its previous chain link sends (fused; -1: none)."""
        out = [-1] * len(plan.fronts)
        if schedule.kind != "fused":
            return out
        producer = plan.source_producer
        for chain in schedule.groups:
            for below, f in itertools.pairwise(chain):
                out[f] = next(self._source_index[s] for s in plan.fronts[f].sources if producer.get(s) == below)
        return out

    def _fused(self, inject, rhs_in, refactor: bool, cooperative: bool | None = None, cols=None):
        """The one launch of a fused schedule (serial, instance_blocks): factor (if ``refactor``), up
        and down. LANES: ``cooperative`` (default: on CUDA) launches the barrier driver as ``ceil(B / k)``
        blocks of ``k x width`` threads; otherwise the sequential driver, one task per block."""
        kernels = self._front_kernels(cooperative)
        dim, block_dim = self.B, self._front_block_dim
        if self._lanes:
            blocks = -(-self.B // self.schedule.k)
            cooperative = not self.device.is_cpu if cooperative is None else cooperative
            dim, block_dim = (blocks * self.schedule.block_dim, self.schedule.block_dim) if cooperative else (blocks, 1)
        if self._special is not None:  # its step and resolve kernels
            kernel = kernels[0] if refactor else kernels[1]
            inputs = [self.work, self._X, self._S] + ([self.flags] if refactor else [inject, rhs_in])
        else:
            kernel = kernels[0]
            inputs = [self.tables, self.work, self.flags, self._X, self._S, inject, rhs_in]
            if self._lanes:
                inputs += [self._level_start, self._group_start, self._group_fronts, self.schedule.k, self.schedule.block_dim, int(refactor)]
            else:
                inputs += [self._group_start, self._group_fronts, int(refactor)]
            inputs.append(cols if cols is not None else self._one_column)
        wp.launch(kernel, dim=dim, block_dim=block_dim, device=self.device, inputs=inputs)

    def _injection(self, on, shift: int):
        """Per table source, the offset of its injected right-hand side (-1: none; offsets start at
        ``shift`` words into the instance's row of ``rhs``), for blocks ``on``; and the blocks' width."""
        sl = as_slice(on)
        if sl.kind == "dof":
            raise NotImplementedError("Solver.solve: on=u.dofs is not supported; pass whole blocks (the tangents u, twists x or free blocks)")
        key = (sl.base.key, sl.kind, sl.elements, sl.frames, shift)
        if key not in self._injections:
            sym = self.plan.symbolic
            if sl.base.key not in sym.ranges:
                raise ValueError(f"Solver.solve: {sl.describe()} is not in this problem")
            carrier = {}  # block -> a source whose slot is exactly that block
            for s in range(sym.n_sources):
                es = sym.src_entries[s]
                if len(es) == 1 and es[0][0] == 0 and es[0][3] == 0 and es[0][1] == sym.widths[es[0][2]] == es[0][4]:
                    carrier.setdefault(es[0][2], s)
            inject = np.full(max(len(self._source_index), 1), -1, np.int32)
            width = 0
            for row in sym.block_ids(sl):
                for blk in row:
                    if not sym.widths[blk]:
                        continue
                    s = carrier.get(blk)
                    if s is None:
                        raise ValueError(f"Solver.solve: {sym.label(blk)} has no term whose slot is that block; "
                                         f"add one on {sl.name} (e.g. br.quadratic or br.damping) to solve on it")
                    inject[self._source_index[s]] = shift + width
                    width += sym.widths[blk]
            self._injections[key] = (wp.array(inject, dtype=wp.int32, device=self.device), width)
        return self._injections[key]

    def _down(self, cols=None):
        for launch in reversed(self.schedule.launches):
            wp.launch(fronts.down_kernel, dim=self.B * len(launch), block_dim=self._front_block_dim, device=self.device,
                      inputs=[self.tables, self.work, self._X, self._S, self._group_start, self._group_fronts, launch[0],
                              cols if cols is not None else self._one_column])

    def _front_kernel_names(self) -> list[str]:
        return [kernel.key for kernel in self._front_kernels()]

    def _front_kernels(self, cooperative: bool | None = None) -> list:
        """The front kernels this solver launches (``_fused``: step then resolve when specialised).
        LANES: the barrier drivers if ``cooperative`` (default: on CUDA), else the sequential ones."""
        sequential = self._lanes and (self.device.is_cpu if cooperative is None else not cooperative)
        if self._special is not None:
            suffix = "_sequential" if sequential else ""
            return [getattr(self._special, "step_kernel" + suffix), getattr(self._special, "resolve_kernel" + suffix)]
        if self._lanes:
            return [lanes.lanes_kernel_sequential if sequential else lanes.lanes_kernel]
        if self._tiles:
            names = sorted({blocks.kernel_name(key, li if self.specialized else None)
                            for li, launch in enumerate(self.schedule.launches) for key, _, _ in self.schedule.tile_runs(launch)})
            return [fronts.gather_kernel] + [getattr(self._blocks, name) for name in names] + [fronts.down_kernel]
        return [fronts.fused_kernel] if self.schedule.one_launch else [fronts.up_kernel, fronts.down_kernel]

    def _kernels(self) -> list:
        """Every Warp kernel this solver launches."""
        rest = [launch.kernel for launch in self._residual_launches + self._coefficient_launches]
        return self._front_kernels() + rest + [_gather_dofs, _gather_twists, _copy_solution, _gather_columns, _gather_rows, _scatter_rows]

    def _load_modules(self) -> list[dict]:
        """Load (compile, or read from Warp's kernel cache) every module the solver launches, timed.

        Returns one record per module: its name, seconds, and whether it was compiled (cold) or
        found in the kernel cache (warm). Loading here keeps compilation out of the first launch
        and out of graph capture.
        """
        records, seen = [], set()
        for kernel in self._kernels():
            module = kernel.module
            if id(module) in seen:
                continue
            seen.add(id(module))
            block_dim = self._module_block_dim(module)
            before = self._cached(module, block_dim)
            t0 = time.perf_counter()
            module.load(self.device, block_dim=block_dim)
            records.append({"module": module.name, "seconds": time.perf_counter() - t0, "compiled": not before})
        return records

    def _module_block_dim(self, module):
        """The block size ``module`` is launched at (a module's hash depends on it): 1 on the CPU; the
        LANES block for the table-driven instance-blocks module, whose launches set it; else None, the
        module's own option (front modules: FRONT_BLOCK_DIM, the specialised LANES block, or the BLOCK
        module's tile threads; passed at their launches too), or Warp's 256."""
        if self.device.is_cpu:
            return 1
        if self._lanes and module is lanes.lanes_kernel.module:
            return self.schedule.block_dim
        return None

    def _cached(self, module, block_dim) -> bool:
        """Whether ``module``'s binary for this device is already loaded or in Warp's kernel cache."""
        if module.execs.get((self.device.context, block_dim)) is not None:
            return True
        try:
            ident = module.get_module_identifier(block_dim)
            name = module._get_compile_output_name(self.device, block_dim=block_dim)
        except Exception:  # noqa: BLE001 - a private Warp API; without it, report the load as cold
            return False
        return os.path.exists(os.path.join(wp.config.kernel_cache_dir, ident, name))

    def _coefficients(self):
        for launch in self._coefficient_launches:
            wp.launch(launch.kernel, dim=launch.dim, inputs=launch.inputs, device=self.device)

    def _frames3(self, array, n: int, dtype, what: str):
        """View a per-instance array ``(B, [T,] n)`` as ``(B, T, n)``."""
        x = self._twists
        T = (x or self._tangents).n_frames
        if array is None:
            raise ValueError(f"br.compile: {what} is needed by the solver; pass it to br.tangents/br.twists")
        if not (hasattr(array, "ptr") and hasattr(array, "device")):
            array = wp.array(np.ascontiguousarray(array, dtype=np.float32), dtype=dtype, device=self.device)
        if array.dtype != dtype:
            raise TypeError(f"br.compile: {what} must be a wp.array of {wp.types.type_repr(dtype)}, got {wp.types.type_repr(array.dtype)}")
        if str(array.device) != str(self.device):
            raise ValueError(f"br.compile: {what} is on {array.device}, the solver on {self.device}")
        if array.size != self.B * T * n:
            raise ValueError(f"br.compile: {what} has shape {array.shape}; expected {(self.B,) + ((T,) if T > 1 else ()) + (n,)}")
        return array.reshape((self.B, T, n))

    def _factor_arrays(self):
        x = self._twists
        if x is None:
            dummy_s = wp.zeros((1, 1, 1), dtype=wp.spatial_vector, device=self.device)
            return dummy_s, wp.zeros((1, 1, 1), dtype=wp.spatial_matrix, device=self.device)
        S = self._frames3(x.S, x.robot.n_dofs, wp.spatial_vector, f"the motion subspaces S of {x.name!r}")
        if x.X is None:
            X = wp.zeros((1, 1, 1), dtype=wp.spatial_matrix, device=self.device)
        else:
            X = self._frames3(x.X, x.robot.n_bodies, wp.spatial_matrix, f"the frame changes X of {x.name!r}")
        return S, X

    def _bind_terms(self):
        sym = self.plan.symbolic
        if len(sym.bound) != len(sym.terms):
            raise ValueError("br.compile: the plan's problem has no bound terms (plan a br.Problem, not a bare symbolic view)")
        for (start, end), bound in zip(sym.term_sources, sym.bound):
            if end == start:
                continue
            term = bound.term
            if isinstance(term, Residual):
                self._bind_residual(bound, start, end)
            elif isinstance(term, Damping):
                self._bind_damping(bound, start, end)
            elif isinstance(term, Quadratic):
                self._bind_quadratic(bound, start, end)

    def _bind_residual(self, bound, start: int, end: int):
        term: Residual = bound.term
        slices = [bound.bindings[n] for n in term.samples]
        ref = slices[0]
        E, Ts = len(ref.elements), len(ref.frames)
        kinds = {n: bound.bindings[n].kind for n in term.samples}
        widths = {n: (1 if kinds[n] == "dof" else bound.bindings[n].owner.element_width(bound.bindings[n].elements[0])) for n in term.samples}
        tag = linearize.tag_of(term, kinds, widths)
        kernel, text = linearize.build(term, kinds, widths, tag)
        self._residual_signatures.append(linearize.signature(term, kinds, widths, tag))
        self.generated[f"linearize_{term.name}"] = text
        slot0 = self.workspace.slots + self.plan.layout.slot_offset[start]
        inputs = [self.work, slot0, E, self._values3(bound.weight, wp.float32, ref, f"term {bound.name!r}: weight")]
        for n in term.samples:
            sl = bound.bindings[n]
            if sl.kind == "twist":
                inputs.append(self._frames3(sl.base.pose, sl.base.robot.n_bodies, wp.transform, f"the poses of {sl.base.name!r}"))
                inputs += [_ints(sl.elements, self.device), _ints(sl.frames, self.device)]
            elif sl.kind == "dof":
                inputs.append(self._frames3(sl.base.q, sl.base.robot.n_dofs, wp.float32, f"the joint coordinates q of {sl.base.name!r}"))
                inputs += [_ints(sl.elements, self.device), _ints(sl.frames, self.device)]
        for n in term.values:
            inputs.append(self._values3(bound.bindings[n], term.annotation(n), ref, f"term {bound.name!r}: argument {n!r}"))
        self._residual_terms.append(_Launch(kernel, (E * Ts, self.B), inputs))  # instances vary fastest

    def _fuse_residuals(self):
        """``linearize()``'s one launch: the fused kernel over the residual terms bound, in their order."""
        if not self._residual_terms:
            return
        kernel, self.generated["linearize_fused"] = linearize.build_fused(self._residual_signatures)
        inputs = linearize.fused_inputs(self.work, [(t.inputs, t.dim[0]) for t in self._residual_terms])
        n = sum(t.dim[0] for t in self._residual_terms)
        self._residual_launches = [_Launch(kernel, (n, self.B), inputs)]

    def _values3(self, value, annotation, ref, what: str):
        """A value argument or weight as a 3-D array ``(B|1, Ts|1, E|1)`` of its type."""
        dtype = wp.float32 if annotation in (float, wp.float32) else (wp.int32 if annotation is int else annotation)
        shape, _ = value_type_shape(annotation)
        if isinstance(value, PerInstance):
            value = value.values
            lead_map = {(self.B,): (self.B, 1, 1)}
        else:
            lead_map = value_layouts(ref, ref.has_frame_axis)
        if hasattr(value, "ptr") and hasattr(value, "device"):
            value = _same_layout(value, dtype)
            lead = tuple(value.shape) if value.dtype == dtype else tuple(value.shape[: value.ndim - len(shape)])
            if lead not in lead_map:
                raise ValueError(f"{what}: shape {tuple(value.shape)} does not fit")
            if value.dtype != dtype:
                raise TypeError(f"{what}: bind a wp.array of {wp.types.type_repr(dtype)} by reference (got {wp.types.type_repr(value.dtype)})")
            if str(value.device) != str(self.device):
                raise ValueError(f"{what}: array is on {value.device}, the solver on {self.device}; move it with .to()")
            return value.reshape(lead_map[lead])
        arr = np.asarray(value, dtype=np.float32 if dtype is not wp.int32 else np.int32)
        lead = arr.shape[: arr.ndim - len(shape)]
        if lead not in lead_map:
            raise ValueError(f"{what}: shape {arr.shape} does not fit")
        arr = np.ascontiguousarray(arr.reshape(lead_map[lead] + tuple(shape)))
        return wp.array(arr, dtype=dtype, device=self.device)

    def _bind_damping(self, bound, start: int, end: int):
        sl = bound.term.blocks
        weight = bound.term.weight
        B, Ts = self.B, len(sl.frames)
        per_src, n_per_frame = block_term_sources(sl)
        mode, n_values = 0, 1  # mode 0: one weight; 1: per coordinate; 2: per block
        if isinstance(weight, PerInstance):
            rows = coefficients.as_instance_rows(weight.values, B, 1, self.device, f"term {bound.name!r}: weight")
        elif isinstance(weight, (int, float, np.number)):
            rows = coefficients.as_instance_rows(np.float32(weight), B, 1, self.device, f"term {bound.name!r}: weight")
        else:
            size = _scalar_count(weight)
            framed_values = sl.has_frame_axis and size in (Ts * n_per_frame, B * Ts * n_per_frame)
            n_values = Ts * n_per_frame if framed_values else n_per_frame
            rows = coefficients.as_instance_rows(weight, B, n_values, self.device, f"term {bound.name!r}: weight")
            mode = 1 if sl.kind in ("tangent", "dof") else 2
        base = n_per_frame if n_values > n_per_frame else 0
        firsts = [fi * base + coords[0] if mode else 0 for fi, _, coords in per_src]
        slots = [self.workspace.coefficient_offset[s] for s in range(start, end)]
        widths = [self.plan.symbolic.src_width[s] for s in range(start, end)]
        self._coefficient_launches.append(_Launch(coefficients.damping_kernel, (end - start, B), [
            self.work, rows, _ints(slots, self.device), _ints(widths, self.device), _ints(firsts, self.device), mode]))

    def _bind_quadratic(self, bound, start: int, end: int):
        sl = bound.term.blocks
        M = bound.term.M
        B, Ts, E = self.B, len(sl.frames), len(sl.elements)
        w = sl.owner.element_width(sl.elements[0])
        size = _scalar_count(M)
        per_instance_blocks = size // (w * w)
        if per_instance_blocks in (B * Ts * E, Ts * E) and sl.has_frame_axis:
            n_blocks = Ts * E
        elif per_instance_blocks in (B * E, E):
            n_blocks = E
        else:
            n_blocks = 1
        rows = coefficients.as_instance_rows(M, B, n_blocks * w * w, self.device, f"term {bound.name!r}: M")
        firsts = []
        for fi, e, _ in block_term_sources(sl)[0]:
            b = (fi * E + e) if n_blocks == Ts * E else (e if n_blocks == E else 0)
            firsts.append(b * w * w)
        slots = [self.workspace.coefficient_offset[s] for s in range(start, end)]
        self._coefficient_launches.append(_Launch(coefficients.matrix_kernel, (end - start, B), [
            self.work, rows, _ints(slots, self.device), _ints([w] * (end - start), self.device), _ints(firsts, self.device)]))

    def _build_twist_table(self):
        """Solution offset of every (frame, body) twist (-1: none stored), for ``Step.twists``."""
        x = self._twists
        if x is None:
            return None
        r = self.plan.symbolic.ranges[x.key]
        sol = self.plan.layout.solution_offset
        table = []
        for t in range(r.n_frames):
            for b in range(x.robot.n_bodies):
                o = sol[r.base + t * r.n_elements + b]
                table.append(self.workspace.solution + o if o >= 0 else -1)
        return wp.array(np.asarray(table, np.int32), dtype=wp.int32, device=self.device)

    def _build_decrement_table(self):
        """Words of every front's forward-substitution vector ``y_f`` (its first ``n_e`` right-hand-side
        words after the upward sweep), for ``Step.decrement``."""
        ws, layout = self.workspace, self.plan.layout
        words = [ws.rhs + layout.rhs_offset[f.index] + r for f in self.plan.fronts for r in range(f.n_e)]
        return wp.array(np.asarray(words, np.int32), dtype=wp.int32, device=self.device)

    def _build_dof_rhs_table(self):
        """Per (frame, dof) of the tangent set (frame-major, as ``Step.dofs``), its word within one
        column of the values ``solve(rhs=..., on=u)`` injects (``_injection``'s block order)."""
        u = self._tangents
        sym = self.plan.symbolic
        at, width = {}, 0  # tangent block -> its first word in a column
        for row in sym.block_ids(as_slice(u)):
            for blk in row:
                at[blk] = width
                width += sym.widths[blk]
        table = []
        for t in range(u.n_frames):
            for d in range(u.robot.n_dofs):
                b, j = u.robot.dof_body[d]
                table.append(at[sym.block_id(u, b, t)] + j)
        return wp.array(np.asarray(table, np.int32), dtype=wp.int32, device=self.device)

    def _build_dof_table(self):
        """Solution offset of every (frame, dof) of the tangent set, for ``Step.dofs``."""
        u = self._tangents
        if u is None:
            return None
        sym = self.plan.symbolic
        r = sym.ranges[u.key]
        sol = self.plan.layout.solution_offset
        table = []
        for t in range(r.n_frames):
            for d in range(u.robot.n_dofs):
                b, j = u.robot.dof_body[d]
                table.append(self.workspace.solution + sol[r.base + t * r.n_elements + b] + j)
        return wp.array(np.asarray(table, np.int32), dtype=wp.int32, device=self.device)


@wp.kernel
def _gather_dofs(work: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.float32)):
    i, k = wp.tid()
    out[i, k] = work[i, table[k]]


@wp.kernel
def _sum_squares(work: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.float32)):
    i = wp.tid()
    acc = wp.float32(0.0)
    for k in range(table.shape[0]):
        v = work[i, table[k]]
        acc += v * v
    out[i] = acc


@wp.kernel
def _copy_solution(work: wp.array2d(dtype=wp.float32), first: int, out: wp.array2d(dtype=wp.float32), at: int):
    i, k = wp.tid()
    out[i, at + k] = work[i, first + k]


@wp.kernel
def _gather_columns(cols: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), first: int, n_solution: int,
                    out: wp.array3d(dtype=wp.float32)):
    i, c, k = wp.tid()
    out[i, c, k] = cols[i, c * n_solution + table[k] - first]


@wp.kernel
def _gather_rows(src: wp.array3d(dtype=wp.float32), rows: wp.array2d(dtype=wp.int32), scale: float,
                 active: wp.array(dtype=wp.int32), at: wp.array(dtype=wp.int32), width: int, out: wp.array2d(dtype=wp.float32)):
    """``dim = (B, K, n)``: ``out[i, c * width + at[k]] = scale * src[i, rows[i, c], k]`` for the active
    columns ``c < active[i]``, 0 for the others (their rows are not read). ``src``: ``(B, R, n)``
    dof rows; ``out``: ``(B, K x width)`` injected right-hand sides; ``at``: ``(n,)``."""
    i, c, k = wp.tid()
    v = wp.float32(0.0)
    if c < active[i]:
        v = scale * src[i, rows[i, c], k]
    out[i, c * width + at[k]] = v


@wp.kernel
def _scatter_rows(cols: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), first: int, n_solution: int,
                  rows: wp.array2d(dtype=wp.int32), active: wp.array(dtype=wp.int32), scale: float,
                  out: wp.array3d(dtype=wp.float32)):
    """``dim = (B, K, n)``: ``out[i, rows[i, c], k] = scale * cols[i, c * n_solution + table[k] - first]``
    for the active columns ``c < active[i]`` only (the others' rows are neither read nor written).
    ``cols``: the column solutions ``(B, K x n_solution)`` (or the workspace with ``first = n_solution
    = 0``); ``table``: ``(n,)`` solution words of the dofs; ``out``: ``(B, R, n)`` dof rows."""
    i, c, k = wp.tid()
    if c < active[i]:
        out[i, rows[i, c], k] = scale * cols[i, c * n_solution + table[k] - first]


@wp.kernel
def _gather_twists(work: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.spatial_vector)):
    i, k = wp.tid()
    x = wp.spatial_vector()
    o = table[k]
    if o >= 0:
        for r in range(6):
            x[r] = work[i, o + r]
    out[i, k] = x


class Step:
    """The solution of the last ``step()`` or ``solve()``; read it with ``dofs`` (and ``twists``).

    Attributes:
        columns: ``None`` for one right-hand side; else the column count of a multi-column solve.
    """

    def __init__(self, solver: Solver, columns: int | None = None):
        self.solver = solver
        self.columns = columns

    def dofs(self, u, out=None):
        """Write the step on the tangents ``u`` into ``out`` and return it.

        ``out``: float32, ``(B, [T,] n_dofs)``, or ``(B, columns, [T,] n_dofs)`` after a multi-column solve.
        """
        s = self.solver
        if not isinstance(u, TangentSet) or u is not s._tangents:
            raise ValueError("Step.dofs: pass the tangent set the problem was built on")
        per = ((u.frames,) if u.frames else ()) + (u.robot.n_dofs,)
        n = u.n_frames * u.robot.n_dofs
        shape = (s.B,) + ((self.columns,) if self.columns else ()) + per
        if out is None:
            out = wp.empty(shape, dtype=wp.float32, device=s.device)
        if tuple(out.shape) != shape or out.dtype != wp.float32:
            raise ValueError(f"Step.dofs: out must be a float32 wp.array of shape {shape}, got {tuple(out.shape)}")
        if self.columns:
            ws = s.workspace
            wp.launch(_gather_columns, dim=(s.B, self.columns, n), device=s.device,
                      inputs=[s._column_solutions, s._dof_table, ws.solution, ws.words - ws.solution,
                              out.reshape((s.B, self.columns, n))])
        else:
            wp.launch(_gather_dofs, dim=(s.B, n), device=s.device, inputs=[s.work, s._dof_table, out.reshape((s.B, n))])
        return out

    def dof_words(self, u):
        """The step on the tangents ``u`` where it lies, without a copy: ``(work, table)`` with dof ``k`` of
        instance ``i`` (frame-major, as ``dofs``) at ``work[i, table[k]]``; ``work`` is the solver's
        float32 ``(B, words)`` workspace view, ``table`` an int32 ``wp.array``. For kernels that consume
        the step in place (saving ``dofs``' launch); valid until the next ``step()`` or ``solve()``.
        One right-hand side only."""
        s = self.solver
        if self.columns:
            raise NotImplementedError("Step.dof_words: read a multi-column solve with Step.dofs")
        if not isinstance(u, TangentSet) or u is not s._tangents:
            raise ValueError("Step.dof_words: pass the tangent set the problem was built on")
        return s.work, s._dof_table

    def decrement_words(self):
        """``(work, table)``: the forward-substitution vector ``y = L^-1 h`` of the last factorization,
        in place (``work[i, table[k]]``, every front's eliminated rows), so that ``|y|^2 = h^T H^-1 h``
        per instance; ``h`` is ``g`` after ``step()``, ``g + A^T v`` after ``solve()``. One right-hand
        side only; valid until the next ``step()`` or ``solve()``."""
        s = self.solver
        if self.columns:
            raise NotImplementedError("Step.decrement_words: one right-hand side only (columns=1)")
        return s.work, s._decrement_table

    def decrement(self, out=None):
        """``h^T H^-1 h = |L^-1 h|^2`` per instance into ``out`` (float32, ``(B,)``) and return it: the
        squared Newton decrement of the step (``h = g``), from the stored factors without a solve.
        For a Gauss-Newton/LM model ``0.5 |r + J z|^2 + 0.5 z^T D z`` with ``H = J^T J + D``, the model's
        predicted reduction at the step is ``0.5 (decrement + z^T D z)``."""
        s = self.solver
        work, table = self.decrement_words()
        if out is None:
            out = wp.empty(s.B, dtype=wp.float32, device=s.device)
        if tuple(out.shape) != (s.B,) or out.dtype != wp.float32:
            raise ValueError(f"Step.decrement: out must be a float32 wp.array of shape ({s.B},), got {tuple(out.shape)}")
        wp.launch(_sum_squares, dim=s.B, device=s.device, inputs=[work, table, out])
        return out

    def twists(self, x, out=None):
        """Write the body twists ``x`` of the step (recovered by eq. 6, or eliminated) into ``out``.

        ``out``: ``wp.spatial_vector``, ``(B, [T,] n_bodies)``; bodies fixed to the world read zero.
        One right-hand side only.
        """
        s = self.solver
        if not s.resolve:
            raise NotImplementedError("Step.twists: this solver was compiled with resolve=False (dofs only: the twists are "
                                      "not recovered); compile with resolve=True to read them")
        if self.columns:
            raise NotImplementedError("Step.twists: read twists of a one-column solve (columns=1)")
        if x is not s._twists:
            raise ValueError("Step.twists: pass the twist set the problem was built on")
        n = x.n_frames * x.robot.n_bodies
        shape = (s.B,) + ((x.frames,) if x.frames else ()) + (x.robot.n_bodies,)
        if out is None:
            out = wp.empty(shape, dtype=wp.spatial_vector, device=s.device)
        if tuple(out.shape) != shape or out.dtype != wp.spatial_vector:
            raise ValueError(f"Step.twists: out must be a wp.spatial_vector array of shape {shape}, got {tuple(out.shape)}")
        wp.launch(_gather_twists, dim=(s.B, n), device=s.device, inputs=[s.work, s._twist_table, out.reshape((s.B, n))])
        return out


def _check_dofs_only(plan):
    """``resolve=False`` needs fronts without twist columns: a twist eliminated or in a separator
    is read back through its recovery (eq. 6), which a dofs-only solver drops."""
    sym = plan.symbolic
    for f in plan.fronts:
        twist = next((b for b in f.eliminated + f.separator if sym.kinds[b] == "twist"), None)
        if twist is not None:
            where = "eliminates" if twist in f.eliminated else "has in its separator"
            raise ValueError(
                f"br.compile: resolve=False builds a dofs-only solver, but front {f.index} "
                f"(V = {', '.join(sym.label(b) for b in f.eliminated)}) {where} the twist {sym.label(twist)}; "
                f"use resolve=True, or the dense or frames order (no twist as a front column)"
            )


def _scalar_count(value) -> int:
    """Float32 scalars in an array (a ``wp.array`` of vectors or matrices counts their components)."""
    if hasattr(value, "ptr") and hasattr(value, "dtype"):
        return int(value.size) * wp.types.type_size(value.dtype)
    return int(np.asarray(value).size)


def _instance_minor(shape: tuple[int, int], dtype, device):
    """A zeroed ``(B, n)`` array indexed ``[instance, word]`` but stored word-major (``n x B``), so
    that the threads of neighbouring instances touch neighbouring addresses (coalesced on CUDA)."""
    B, n = shape
    storage = wp.zeros((max(n, 1), B), dtype=dtype, device=device)
    size = wp.types.type_size_in_bytes(dtype)
    view = wp.array(ptr=storage.ptr, dtype=dtype, shape=(B, n), strides=(size, size * B), device=device)
    view._ref = storage  # the view owns no memory: keep the storage alive with it
    return view


def _same_layout(array, dtype):
    """``array`` viewed as ``dtype`` where both are vector types of one length and scalar (e.g. Newton's
    ``vec4`` quaternion targets for a ``wp.quat`` argument), by reference; else ``array`` itself."""
    a, b = array.dtype, dtype
    shapes = [getattr(t, "_shape_", None) for t in (a, b)]
    if a is b or shapes[0] is None or len(shapes[0]) != 1 or shapes[0] != shapes[1]:
        return array
    if a._wp_scalar_type_ is not b._wp_scalar_type_ or not array.is_contiguous:
        return array
    view = wp.array(ptr=array.ptr, dtype=b, shape=array.shape, device=array.device)
    view._ref = array  # keep the owner alive
    return view


def _ints(values, device):
    return wp.array(np.asarray(values if values else [0], np.int32), dtype=wp.int32, device=device)


def _free_memory(device):
    """Free bytes on a CUDA device; physical memory for the CPU."""
    if device.is_cuda:
        return device.free_memory
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


