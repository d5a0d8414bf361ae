"""``br.compile``: lower a plan under a schedule to Warp kernels bound to a problem's arrays; the ``Solver``.

The solver owns one float32 workspace row per instance (``codegen.tables.Workspace``) and a
per-instance, per-front pivot flag, and delegates: the problem's arrays to ``binding`` (linearize and
coefficient gathers), the fronts to one driver per worker kind (``drivers``), the row tables of reads
and writes to ``rows``, module loading to ``modules``. After ``compile`` nothing is allocated and
nothing synchronizes, so ``linearize()``, ``factor()`` and ``step()`` are capturable with
``wp.ScopedCapture`` (``solve`` with given shapes after its first call).
"""

from __future__ import annotations

import time

import numpy as np
import warp as wp

from ..codegen import coefficients, fronts, tables
from ..codegen.writer import Provenance
from ..plan import symbolic
from ..problem.dofrows import DofRows
from ..schedule import SPECIALIZED_KINDS, Schedule, Worker
from ..units import FLOAT_BYTES, format_bytes
from . import drivers, modules, response, rows
from .binding import Binding, bound_problem, live_sets
from .step import Step
from .storage import free_memory, instance_minor, ints


def compile(plan, schedule: Schedule, device=None, specialize: bool = False, columns: int = 1,  # noqa: A001 - the paper's name
            shared_memory_budget: int | None = None, resolve: bool = True, rhs_tile: int = 1, *, problem=None) -> Solver:
    """Generate and load the kernels of ``plan`` under ``schedule`` on ``device``, bound to ``problem``'s arrays.

    Args:
        plan, schedule: A ``Plan`` (``br.plan``: symbolic) and a ``br.Schedule`` built from it; device: a Warp device.
        specialize: One kernel per (plan, launch) with literal offsets (serial, instance_blocks, cooperative, fused).
        columns: The most right-hand sides one ``solve`` takes per instance; rhs_tile: how many (1..``columns``)
            one sweep carries through the stored factors (1 for plan-specialised instance_blocks).
        shared_memory_budget: Bytes per block for the tile schedules (default: the device's most); above it, split factors.
        resolve: Recover the substituted twists in every downward sweep; ``False`` (dense and frames orders
            only): dofs-only. problem: the bound ``br.Problem`` (default: the plan's; else one of its structure).

    Raises:
        ValueError: Before any launch: another plan's schedule, a workspace or a class that does not fit, ``resolve``.
        NotImplementedError: ``specialize`` with levels or paths; ``rhs_tile > 1`` with one-column kernels (docs/library.md).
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
    if rhs_tile > 1 and specialize and getattr(schedule, "kind", None) == "instance_blocks":
        raise NotImplementedError(
            f"br.compile: rhs_tile={rhs_tile} with the plan-specialised {schedule.kind} kernels (one column per sweep); use "
            f"specialize=False, or the serial or a tile schedule (cooperative, fused), whose specialised kernels take column tiles")
    return Solver(plan, schedule, device, specialize=specialize, columns=int(columns), shared_memory_budget=shared_memory_budget,
                  resolve=bool(resolve), rhs_tile=int(rhs_tile), problem=problem)


class Solver:
    """A compiled (plan, schedule), bound to a problem's arrays. See ``br.compile``.

    Attributes:
        plan, schedule: What it was compiled from; problem, symbolic: the bound ``br.Problem`` and its view.
        device: The Warp device; tangents, twists: the problem's sets (``Step.dofs`` / ``Step.twists`` read them).
        work: ``(B, words)`` float32 workspace (fronts, right-hand sides, slots, solutions).
        flags: ``(B, n_fronts)`` int32, 1 where a front's pivot was not positive in the last factor.
        specialized: Whether the fronts run in plan-specialised kernels.
        resolve: Whether the downward sweeps recover the substituted twists (``False``: dofs-only).
        tables: The plan's ``codegen.fronts.FrontTables`` on the device.
        binding, driver, rows: The problem's bound arrays, the fronts' driver, the row tables.
        generated: Name -> text of every generated module; generated_files: their paths.
        compile_seconds: Wall time of generation and loading (``load_seconds`` of it: loading Warp modules).
    """

    def __init__(self, plan, schedule: Schedule, device=None, specialize: bool = False, columns: int = 1,
                 shared_memory_budget: int | None = None, resolve: bool = True, rhs_tile: int = 1, problem=None):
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
        self.resolve, self.specialized = bool(resolve), bool(specialize)
        self.device = dev = wp.get_device(device)
        self.problem = bound_problem(plan, problem)
        self.symbolic = sym = symbolic.of(self.problem)
        self.B = B = sym.instances
        self.columns, self.rhs_tile = columns, rhs_tile
        self.workspace = ws = tables.workspace_layout(plan)
        host, source_index = tables.build_tables(plan, ws, resolve=self.resolve)
        sets = live_sets(self.problem)
        self.twists = next((s for s in sets.values() if s.kind == "twist"), None)
        self.tangents = next((s for s in sets.values() if s.kind == "tangent"), None)
        self.rows = rows.RowTables(plan, sym, ws, self.tangents, self.twists, source_index, rhs_tile, dev)
        words = self.rows.words
        need = FLOAT_BYTES * B * (words + len(plan.fronts) + (columns * self.rows.n_solution if columns > 1 else 0))
        free = free_memory(dev)
        if free is not None and need > free:
            raise ValueError(
                f"br.compile: the workspace needs {format_bytes(need)} ({format_bytes(words * FLOAT_BYTES)} per instance x {B}) "
                f"but {dev} has {format_bytes(free)} free; use fewer instances or a plan with less storage"
            )
        self.work = instance_minor((B, words), wp.float32, dev)
        self.flags = instance_minor((B, len(plan.fronts)), wp.int32, dev)
        # multi-column solves: column c's solution region is copied to [c * n_solution, (c + 1) * n_solution)
        self.column_solutions = instance_minor((B, columns * self.rows.n_solution), wp.float32, dev) if columns > 1 else None
        provenance = Provenance.of("", schedule.kind, plan, schedule)
        self.binding = Binding(self.problem, sym, plan, ws, self.work, dev, provenance)
        self.tables = front_tables = fronts.FrontTables()
        for name, arr in host.items():
            setattr(front_tables, name, arr if name == "has_x" else wp.array(arr, dtype=wp.int32, device=dev))
        starts, members = [0], []
        for g in schedule.groups:
            members.extend(g)
            starts.append(len(members))
        level_start = None
        if schedule.worker is Worker.LANES:  # its table-driven kernel walks the levels
            level_start = ints([launch[0] for launch in schedule.launches] + [len(schedule.groups)], dev)
        fa = drivers.FrontArrays(schedule, dev, B, front_tables, self.work, self.flags, self.binding.X, self.binding.S,
                                 ints(starts, dev), ints(members, dev), level_start)
        block = {"plan": plan, "source_index": source_index, "shared_memory_budget": shared_memory_budget} if schedule.worker is Worker.BLOCK else {}
        self.driver = drivers.make(fa, self.specialized, host, provenance, **block)
        self._io = rows.DofRowsIO(self.rows, B, columns, dev)
        self._response, self._response_slots = {}, {}  # slots per instance -> ResponseBlocks; body list -> its slots
        self._one_column = self.rows.columns(1, 0, 0)  # factor() and step(): column 0, nothing injected
        self._no_rhs = wp.zeros((1, 1), dtype=wp.float32, device=dev)
        self.module_loads = modules.load(self.kernels(), dev, self.driver.block_dim_of)
        self.load_seconds = sum(m["seconds"] for m in self.module_loads)
        self.compile_seconds = time.perf_counter() - t0

    # -- public --------------------------------------------------------------------------------
    def linearize(self):
        """Evaluate every residual term into its slots (``J~^T J~``, ``J~^T r~``, ``r~``): one launch of
        the fused kernel over all terms (none without residual terms)."""
        self.binding.linearize()

    def factor(self):
        """Gather the by-reference coefficients, then assemble, factor and sweep up every front (a
        one-launch schedule, serial or instance_blocks, also solves)."""
        self.binding.gather_coefficients()
        self.driver.run(self.rows.no_inject, self._no_rhs, self._one_column, refactor=True, down=False)

    def step(self) -> Step:
        """Factor and solve: the Gauss-Newton/LM step ``z = -H^-1 g`` over the unknowns."""
        self.binding.gather_coefficients()
        self.driver.run(self.rows.no_inject, self._no_rhs, self._one_column, refactor=True, down=True)
        return Step(self)

    def solve(self, rhs, on, columns: int | None = None, *, dofs: DofRows | None = None, active_columns=None,
              factor: bool = False) -> Step:
        """Solve with the current factorization and ``g + A^T v``: column ``c`` is ``z_c = -H^-1 (g + A^T v_c)``
        (``rhs=br.DofRows(J, rows, scale=-1.0), on=u``: ``H^-1 J_c^T``); a ``Step`` (columns after instances), capturable.

        Args:
            rhs: ``v``: a float32 ``wp.array`` (by reference) of ``B x columns x (coordinates of on)`` values, or a
                ``br.DofRows`` on the tangents or a free block set (``on``; ``K = rhs.rows.shape[1]`` columns).
            on: The blocks ``v`` lives on, each with a term with a slot exactly on it (``br.quadratic``, ``br.damping``).
            dofs: With a ``DofRows`` ``rhs``: where the solutions go (a ``br.DofRows``, same ``K``).
            active_columns: int32 ``(B,)`` (by reference): instance ``b`` reads, sweeps and writes its columns ``c < n_b`` only.
            columns: Right-hand sides per instance (at most the compiled ``columns``; a ``DofRows``' ``K``).
            factor: Factor first, inside the first sweep where the kernels allow (docs/library.md).

        Raises:
            ValueError, TypeError: A block without such a term, bad sizes, shapes, dtypes or devices (docs/library.md).
        """
        if isinstance(rhs, DofRows):
            rhs_in, width, columns, active = self._io.gather(rhs, on, dofs, active_columns, columns)
        else:
            if dofs is not None or active_columns is not None:
                raise ValueError("Solver.solve: dofs= and active_columns= go with rhs=br.DofRows(...) (rows of a dof array)")
            columns = 1 if columns is None else columns
            self._io.check_columns(columns)
            width = self.rows.injection(on, 0)[1]
            rhs_in = coefficients.as_instance_rows(rhs, self.B, columns * width, self.device, "Solver.solve: rhs")
            if rhs_in.shape[0] != self.B:
                raise ValueError(f"Solver.solve: rhs must hold {columns} x {width} values for each of the {self.B} instances")
            active = self.rows.all_active
        self.sweep(rhs_in, on, width, columns, active, factor)
        if dofs is not None:
            self._io.scatter(dofs, on, columns, active, self.work, self.column_solutions)
        return Step(self, columns if columns > 1 else None)

    def sweep(self, rhs_in, on, width: int, columns: int, active, factor: bool = False) -> None:
        """``solve``'s sweeps on validated input: ``rhs_in`` ``(B, >= columns x width)`` injected on ``on``, each
        instance's columns below ``active[i]`` (int32 ``(B,)``; ``rows.all_active``: every one) swept and kept
        (``column_solutions``: the skipped ones read 0)."""
        n = self.rows.n_solution
        one_column = self.driver.one_column
        if factor and not self.driver.factors_with_rhs:
            self.factor()
        elif factor:
            self.binding.gather_coefficients()
        for c0 in range(0, columns, 1 if one_column else self.rhs_tile):
            if one_column:  # column c0's injected values start c0 * width words into a row
                k, inject, cols = 1, self.rows.injection(on, c0 * width)[0], self._one_column
            else:  # column c of the sweep reads its values (c0 + c) * width words into a row
                k = min(self.rhs_tile, columns - c0)
                inject, cols = self.rows.injection(on, 0)[0], self.rows.columns(k, c0, width)
                # a multi-column sweep skips each instance's columns from active[i] on (the structs are cached: set per solve)
                cols.active = active if columns > 1 else self.rows.all_active
            self.driver.run(inject, rhs_in, cols, refactor=factor and self.driver.factors_with_rhs and c0 == 0, down=True)
            if columns > 1:  # the sweep's columns kept in one launch
                wp.launch(rows.copy_solutions, dim=(self.B, k, n), device=self.device,
                          inputs=[self.work, self.workspace.solution, cols.ds, n, self.column_solutions, c0 * n, c0, active])

    def response_blocks(self, x, bodies=None, out=None, *, split=None, split_out=None, count=None):
        """``(A H^-1 A^T)_bb`` per instance for each body of ``bodies`` (names or indices; default every
        body of ``x``), from the current factorization (``factor()`` first), into ``out`` (float32,
        ``(B, len(bodies), 6, 6)``) and return it: the twist response of body ``b`` to a unit wrench on
        ``b`` (with an inertia problem ``H = M(q) + diag(R)``, a contact solver's per-body response
        blocks). Six right-hand sides per body through ``solve(rhs=, on=x)``, as many per sweep as
        compiled (``columns=``); the problem must have no residual terms (``g = 0``). ``split``: per-dof
        weights ``(B, n_dofs)`` of the joints' terms (tree order; Steel's mass splitting): also the split
        blocks into ``split_out``, returning ``(out, split_out)``. ``bodies`` as int32 ``(B, P)`` device slots with
        ``count``: per instance its first ``count[i]`` (see ``runtime.response``). Capturable after the first call."""
        return response.response_blocks(self, x, bodies, out, split, split_out, count)

    def failed(self) -> np.ndarray:
        """``(B, n_fronts)`` bool: fronts whose pivot was not positive in the last factorization."""
        return self.flags.numpy().astype(bool)

    @property
    def generated(self) -> dict:
        """Name -> text of every module generated so far (a plan-specialised resolve kernel appears with
        the first ``solve()``)."""
        return {f.path.stem: f.text for f in self._files()}

    @property
    def generated_files(self) -> list:
        """The paths of ``generated``."""
        return [f.path for f in self._files()]

    def _files(self) -> list:
        return ([self.binding.file] if self.binding.file else []) + self.driver.files

    def kernels(self, cuda: bool | None = None) -> list:
        """Every Warp kernel this solver launches (with ``cuda``: the front kernels it would launch on
        CUDA, ``True``, or the CPU, ``False``, where they differ: ``bench/prebuild.py`` records on the
        CPU what CUDA will load)."""
        return self.driver.kernels(cuda) + self.binding.kernels() + list(rows.KERNELS) + list(response.KERNELS)

    def report(self) -> dict:
        """What the solver is and what its setup cost: the plan and schedule reports, launches,
        kernels, workspace, generated files, compile and module-load seconds (cold vs. cached)."""
        driver = {"shared_memory_budget": None, "shared_memory_bytes_per_block_compiled": None, **self.driver.report()}
        return {
            "plan": self.plan.report().as_dict(),
            **self.schedule.report(cpu=self.device.is_cpu, shared_memory_budget=driver["shared_memory_budget"]),
            **driver,
            "linearize_launches": int(self.binding.linearize_launch is not None),
            "specialized": self.specialized,
            "resolve": self.resolve,
            "kernels": sorted({k.key for k in self.driver.kernels() + self.binding.kernels()}),
            "workspace_bytes_per_instance": self.rows.words * FLOAT_BYTES,
            "workspace_bytes": self.rows.words * FLOAT_BYTES * self.B,
            "rhs_tile": self.rhs_tile,
            "device": str(self.device),
            "structure_hash": self.symbolic.structure_hash(),
            "generated_files": [str(p) for p in self.generated_files],
            "generated_bytes": sum(len(t.encode()) for t in self.generated.values()),
            "compile_seconds": self.compile_seconds,
            "load_seconds": self.load_seconds,
            "modules_compiled": sum(1 for m in self.module_loads if m["compiled"]),
            "modules_cached": sum(1 for m in self.module_loads if not m["compiled"]),
            "module_loads": self.module_loads,
        }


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
