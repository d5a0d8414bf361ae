"""Row tables: where each dof, twist, right-hand-side column and forward-substitution word of a solve
lives in the solver's workspace, and the kernels that read and write them.

Built on the host once (from the plan's layout and the workspace layout), held on the device, read
by ``Step`` (``dofs``, ``twists``, ``decrement``) and by ``Solver.solve`` (responses injected into
the sources that carry them, ``br.DofRows`` gathers and scatters). Workspace rows are instance-major
``work[i, word]`` (see ``runtime.storage.instance_minor``).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..codegen import fronts
from ..problem.blocksets import FreeBlockSet, as_slice
from ..problem.dofrows import DofRows
from .storage import ints

wp.set_module_options({"enable_backward": False})


@wp.kernel
def gather_dofs(work: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.float32)):
    """``out[i, k] = work[i, table[k]]`` (dim ``(B, n)``)."""
    i, k = wp.tid()
    out[i, k] = work[i, table[k]]


@wp.kernel
def sum_squares(work: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.float32)):
    """``out[i] = sum_k work[i, table[k]]^2`` (dim ``B``)."""
    i = wp.tid()
    acc = wp.float32(0.0)
    for k in range(table.shape[0]):
        v = work[i, table[k]]
        acc += v * v
    out[i] = acc


@wp.kernel
def copy_solutions(work: wp.array2d(dtype=wp.float32), first: int, shifts: wp.array(dtype=wp.int32), n_solution: int,
                   out: wp.array2d(dtype=wp.float32), at: int, first_column: int, active: wp.array(dtype=wp.int32)):
    """``dim = (B, k, n_solution)``: a sweep's ``k`` column solutions kept, ``out[i, at + c * n_solution + w]
    = work[i, first + shifts[c] + w]`` (``shifts``: the sweep's solution shifts, ``fronts.Columns.ds``); zero
    for a column the sweep skipped (``first_column + c >= active[i]``)."""
    i, c, w = wp.tid()
    v = wp.float32(0.0)
    if first_column + c < active[i]:
        v = work[i, first + shifts[c] + w]
    out[i, at + c * n_solution + w] = v


@wp.kernel
def gather_columns(cols: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), first: int, n_solution: int,
                   out: wp.array3d(dtype=wp.float32)):
    """``out[i, c, k]``: dof ``k`` of column ``c``'s kept solution (dim ``(B, columns, n)``)."""
    i, c, k = wp.tid()
    out[i, c, k] = cols[i, c * n_solution + table[k] - first]


@wp.kernel
def gather_rows(src: wp.array3d(dtype=wp.float32), rows: wp.array2d(dtype=wp.int32), scale: float,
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
def scatter_rows(cols: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), first: int, n_solution: int,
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
def gather_twists(work: wp.array2d(dtype=wp.float32), table: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.spatial_vector)):
    """``out[i, k]``: the twist at words ``table[k] ..`` (zero where ``table[k] < 0``)."""
    i, k = wp.tid()
    x = wp.spatial_vector()
    o = table[k]
    if o >= 0:
        for r in range(6):
            x[r] = work[i, o + r]
    out[i, k] = x


KERNELS = (gather_dofs, sum_squares, copy_solutions, gather_columns, gather_rows, scatter_rows, gather_twists)


class RowTables:
    """The solver's row tables (see the module docstring).

    Attributes:
        dofs: ``(T x n_dofs,)`` solution word of every (frame, dof) of the tangents, frame-major.
        twists_table: ``(T x n_bodies,)`` first solution word of every (frame, body) twist, ``-1``: none stored.
        decrement: Words of every front's forward-substitution vector ``y_f``.
        n_solution: Solution words per column (unknowns, then recovered twists).
        words: Workspace words per instance (with the extra columns' slabs).
        column_slab: Words of one extra right-hand-side column's ``[rhs | solutions]`` slab.
    """

    def __init__(self, plan, sym, workspace, tangents, twists, source_index: dict, rhs_tile: int, device):
        self.plan, self.sym, self.workspace, self.device = plan, sym, workspace, device
        self.tangents, self.twists = tangents, twists
        self.source_index, self.n_sources = source_index, max(len(source_index), 1)
        ws, layout = workspace, plan.layout
        sol = layout.solution_offset
        n_solution = ws.words - ws.solution
        self.n_solution = n_solution
        self.column_slab = (ws.slots - ws.rhs) + n_solution  # columns 1 .. rhs_tile - 1: a slab each after the row's words
        self.words = ws.words + (rhs_tile - 1) * self.column_slab
        self.dofs = self.twists_table = None
        if tangents is not None:
            r = sym.ranges[tangents.key]
            self.dofs = ints([ws.solution + sol[r.base + t * r.n_elements + b] + j for t in range(r.n_frames)
                                for b, j in tangents.robot.dof_body], device)
        if twists is not None:
            r = sym.ranges[twists.key]
            words = [sol[r.base + t * r.n_elements + b] for t in range(r.n_frames) for b in range(twists.robot.n_bodies)]
            self.twists_table = ints([ws.solution + o if o >= 0 else -1 for o in words], device)
        self.decrement = ints([ws.rhs + layout.rhs_offset[f.index] + r for f in plan.fronts for r in range(f.n_e)], device)
        self.no_inject = wp.full(self.n_sources, -1, dtype=wp.int32, device=device)
        self.all_active = wp.full(max(sym.instances, 1), 2**30, dtype=wp.int32, device=device)  # Columns.active: every column
        self._dof_rhs = None
        self._injections, self._columns, self._blocks = {}, {}, {}

    # -- right-hand-side columns ----------------------------------------------------------------
    def column_shift(self, c: int) -> tuple[int, int]:
        """Words from column 0's right-hand-side and solution regions to column ``c``'s in a sweep."""
        if c == 0:
            return 0, 0
        ws = self.workspace
        base = ws.words + (c - 1) * self.column_slab
        return base - ws.rhs, base + (ws.slots - ws.rhs) - ws.solution

    def columns(self, n: int, first: int, width: int):
        """The ``fronts.Columns`` of a sweep of ``n`` columns from column ``first`` (cached: capturable)."""
        key = (n, first, width)
        if key not in self._columns:
            cols = fronts.Columns()
            cols.n, cols.first, cols.width = n, first, width
            shifts = [self.column_shift(c) for c in range(n)]
            cols.dr = ints([d for d, _ in shifts], self.device)
            cols.ds = ints([d for _, d in shifts], self.device)
            cols.active = self.all_active
            self._columns[key] = cols
        return self._columns[key]

    # -- responses -----------------------------------------------------------------------------
    def injection(self, on, shift: int):
        """Per table source, the offset of its injected right-hand side (-1: none; offsets start at
        ``shift`` words into the instance's row of ``rhs``), for blocks ``on``; and the blocks' width."""
        sl = as_slice(on)
        if sl.kind == "dof":
            raise NotImplementedError("Solver.solve: on=u.dofs is not supported; pass whole blocks (the tangents u, twists x or free blocks)")
        key = (sl.base.key, sl.kind, sl.elements, sl.frames, shift)
        if key not in self._injections:
            sym = self.sym
            if sl.base.key not in sym.ranges:
                raise ValueError(f"Solver.solve: {sl.describe()} is not in this problem")
            carrier = {}  # block -> a source whose slot is exactly that block
            for s in range(sym.n_sources):
                es = sym.src_entries[s]
                if len(es) == 1 and es[0][0] == 0 and es[0][3] == 0 and es[0][1] == sym.widths[es[0][2]] == es[0][4]:
                    carrier.setdefault(es[0][2], s)
            inject = np.full(self.n_sources, -1, np.int32)
            offsets, width = self.injection_offsets(sl)
            for blk, at in offsets.items():
                s = carrier.get(blk)
                if s is None:
                    raise ValueError(f"Solver.solve: {sym.label(blk)} has no term whose slot is that block; "
                                     f"add one on {sl.name} (e.g. br.quadratic or br.damping) to solve on it")
                inject[self.source_index[s]] = shift + at
            self._injections[key] = (wp.array(inject, dtype=wp.int32, device=self.device), width)
        return self._injections[key]

    def injection_offsets(self, sl) -> tuple[dict, int]:
        """``({block: first word}, width)``: where each block of ``sl`` (with coordinates) starts within
        one column of the values ``solve(rhs=..., on=sl)`` injects, and the column's width."""
        sym = self.sym
        offsets, width = {}, 0
        for row in sym.block_ids(sl):
            for blk in row:
                if sym.widths[blk]:
                    offsets[blk] = width
                    width += sym.widths[blk]
        return offsets, width

    def block_words(self, blocks):
        """``(T x count x w,)`` solution word of every coordinate of a free block set's blocks (frame-major,
        then block, then coordinate), as ``Step.blocks`` writes them (cached)."""
        key = blocks.key
        if key not in self._blocks:
            r = self.sym.ranges.get(key)
            if r is None:
                raise ValueError(f"Step.blocks: the free blocks {blocks.name!r} are not in this problem")
            sol, ws = self.plan.layout.solution_offset, self.workspace
            words = []
            for t in range(r.n_frames):
                for e in range(r.n_elements):
                    blk = r.base + t * r.n_elements + e
                    words.extend(ws.solution + sol[blk] + j for j in range(self.sym.widths[blk]))
            self._blocks[key] = ints(words, self.device)
        return self._blocks[key]

    def block_rhs(self, blocks):
        """Per coordinate of a free block set (``block_words``' order), its word within one column of the values
        ``solve(rhs=..., on=blocks)`` injects (``injection``'s block order; cached)."""
        key = ("rhs", blocks.key)
        if key not in self._blocks:
            sl = as_slice(blocks)
            at, _ = self.injection_offsets(sl)
            words = [at[blk] + j for row in self.sym.block_ids(sl) for blk in row for j in range(self.sym.widths[blk])]
            self._blocks[key] = ints(words, self.device)
        return self._blocks[key]

    def dof_rhs(self):
        """Per (frame, dof) of the tangents (frame-major, as ``Step.dofs``), its word within one column
        of the values ``solve(rhs=..., on=u)`` injects (``injection``'s block order)."""
        if self._dof_rhs is None:
            u, sym = self.tangents, self.sym
            at, _ = self.injection_offsets(as_slice(u))  # tangent block -> its first word in a column
            self._dof_rhs = ints([at[sym.block_id(u, b, t)] + j for t in range(u.n_frames) for b, j in u.robot.dof_body], self.device)
        return self._dof_rhs


class DofRowsIO:
    """``br.DofRows`` solves: validation, the gather of right-hand sides and the scatter of solutions."""

    def __init__(self, tables: RowTables, B: int, max_columns: int, device):
        self.tables, self.B, self.max_columns, self.device = tables, B, max_columns, device
        self._buffers = {}

    def coordinates(self, on) -> tuple[int, wp.array, wp.array]:
        """``(n, rhs words, solution words)`` of the coordinates a ``DofRows`` solve on ``on`` reads and writes:
        the tangents' dofs x frames (frame-major, as ``Step.dofs``), or a free block set's frames x blocks x
        coordinates (as ``Step.blocks``); the words of each within one injected column, and absolute."""
        t = self.tables
        if on is not None and on is t.tangents:
            return on.n_frames * on.robot.n_dofs, t.dof_rhs(), t.dofs
        if isinstance(on, FreeBlockSet) and on.key in t.sym.ranges:
            solution = t.block_words(on)
            return solution.shape[0], t.block_rhs(on), solution
        raise ValueError("Solver.solve: rhs=br.DofRows(...) lives on the tangents; pass on= the tangent set u the problem was built on "
                         "(or one of its free block sets)")

    def check_columns(self, columns) -> None:
        if not isinstance(columns, (int, np.integer)) or not 1 <= columns <= self.max_columns:
            raise ValueError(f"Solver.solve: columns={columns!r}; this solver was compiled for 1..{self.max_columns} columns "
                             f"(pass columns= to br.compile for more)")

    def gather(self, rhs: DofRows, on, dofs, active_columns, columns):
        """Validate a ``DofRows`` solve and gather its right-hand sides into the injected layout of
        ``solve(rhs=..., on=u, columns=K)``: returns ``(rhs_in, width, K, active)``."""
        n, rhs_words, _ = self.coordinates(on)
        K = rhs.columns
        if columns is not None and columns != K:
            raise ValueError(f"Solver.solve: columns={columns!r} but rhs.rows selects {K} columns per instance; omit columns=")
        self.check_columns(K)
        self._check(rhs, "rhs", n)
        if dofs is not None:
            if not isinstance(dofs, DofRows):
                raise TypeError(f"Solver.solve: dofs must be a br.DofRows (rows of a dof array to write), got {type(dofs).__name__}")
            self._check(dofs, "dofs", n)
            if dofs.columns != K:
                raise ValueError(f"Solver.solve: dofs.rows selects {dofs.columns} columns per instance but rhs.rows {K}; they must match")
        active = self._active(active_columns)
        width = self.tables.injection(on, 0)[1]
        key = (K, width)
        if key not in self._buffers:
            self._buffers[key] = wp.zeros((self.B, K * width), dtype=wp.float32, device=self.device)
        rhs_in = self._buffers[key]
        wp.launch(gather_rows, dim=(self.B, K, n), device=self.device,
                  inputs=[rhs.array, rhs.rows, rhs.scale, active, rhs_words, width, rhs_in])
        return rhs_in, width, K, active

    def scatter(self, dofs: DofRows, on, columns: int, active, work, column_solutions) -> None:
        """Scatter ``dofs.scale`` x the coordinates of every active column's solution into ``dofs``' rows."""
        t = self.tables
        n, _, solution_words = self.coordinates(on)
        if columns > 1:  # from the column solutions, column c at c * n_solution words
            cols, first, stride = column_solutions, t.workspace.solution, t.n_solution
        else:  # from the workspace itself (the table holds absolute words)
            cols, first, stride = work, 0, 0
        wp.launch(scatter_rows, dim=(self.B, columns, n), device=self.device,
                  inputs=[cols, solution_words, first, stride, dofs.rows, active, dofs.scale, dofs.array])

    def _active(self, active_columns):
        if active_columns is None:
            return self.tables.all_active
        if (not isinstance(active_columns, wp.array) or active_columns.dtype != wp.int32
                or tuple(active_columns.shape) != (self.B,)):
            got = (f"{wp.types.type_repr(active_columns.dtype)} of shape {tuple(active_columns.shape)}"
                   if isinstance(active_columns, wp.array) else type(active_columns).__name__)
            raise ValueError(f"Solver.solve: active_columns must be an int32 wp.array of shape ({self.B},) "
                             f"(active columns per instance), got {got}")
        if str(active_columns.device) != str(self.device):
            raise ValueError(f"Solver.solve: active_columns is on {active_columns.device}, the solver on {self.device}; move it with .to()")
        return active_columns

    def _check(self, rows: DofRows, what: str, n: int) -> None:
        if rows.instances != self.B or rows.width != n:
            raise ValueError(f"Solver.solve: {what}.array must have shape ({self.B}, R, {n}) (R rows of the {n} dofs x frames "
                             f"of the tangents, frame-major, or coordinates of the free blocks), got {tuple(rows.array.shape)}")
        if str(rows.device) != str(self.device):
            raise ValueError(f"Solver.solve: {what} is on {rows.device}, the solver on {self.device}; move it with .to()")
