"""Response blocks ``(A H^-1 A^T)_bb`` of a solver's current factorization (``Solver.response_blocks``).

``A`` maps the unknowns to the body twists (``x = A z``, eq. 1), so ``(A H^-1 A^T)_bb`` is the twist
response of body ``b`` to a unit wrench on ``b``: with an inertia problem ``H = M(q) + diag(R)`` the 6x6
blocks a contact solver's propagation needs. Column ``j`` of body ``b``'s block is ``-x_b`` of the solve
``z = -H^-1 A^T e_bj`` (``g = 0``: the problem has no residual terms), so the blocks come from the
response operator ``Solver.solve(rhs=, on=x)`` on the stored factors: 6 right-hand sides per body, as many
per sweep as the solver was compiled for (``columns=``, ``rhs_tile=``), then one gather launch per sweep;
buffers are allocated at the first call for a body list, so later calls are capturable. *Split* blocks
(``split=``, Steel's mass splitting): with the joints eliminated children first (the tree order),
``(A H^-1 A^T)_bb = sum_f y_f y_f^T`` over the forward-substitution values ``y_f = L_f^-1 h_f`` of the
joints' fronts (Steel's per-joint ``u_j^T D_j^-1 u_j``), read back as ``y_f = -(L_f^T e_f + Z_f s_f)`` from
each column's solution and the stored factors (every schedule); the split block is ``sum_w weight_w y_w y_w^T``.
"""

from __future__ import annotations

import warp as wp

from ..codegen.fronts import FrontTables
from ..problem.blocksets import as_slice
from ..problem.terms import Residual
from .storage import ints

wp.set_module_options({"enable_backward": False})  # forward-only: no adjoint code to compile


@wp.kernel
def unit_columns(at: wp.array(dtype=wp.int32), first: int, width: int, out: wp.array2d(dtype=wp.float32)):
    """``dim = (B, n, width)``: column ``c`` of each instance's ``n`` columns holds 1 at word ``at[first + c]``."""
    i, c, w = wp.tid()
    v = wp.float32(0.0)
    if w == at[first + c]:
        v = wp.float32(1.0)
    out[i, c * width + w] = v


@wp.kernel
def gather_response(cols: wp.array2d(dtype=wp.float32), start: int, n_solution: int, twist: wp.array(dtype=wp.int32),
                    pair_block: wp.array(dtype=wp.int32), pair_col: wp.array(dtype=wp.int32), first: int,
                    out: wp.array4d(dtype=wp.float32)):
    """``dim = (B, n)``: ``out[i, pair_block[p], :, pair_col[p]] = -x_b`` of column ``c`` (``p = first + c``),
    ``x_b`` at words ``twist[p] ..`` of that column's solution (zero where ``twist[p] < 0``: a body fixed to
    the world). ``cols``: the kept column solutions (or the workspace, with ``start = n_solution = 0``)."""
    i, c = wp.tid()
    p = first + c
    o = twist[p]
    for r in range(6):
        v = wp.float32(0.0)
        if o >= 0:
            v = -cols[i, c * n_solution + o + r - start]
        out[i, pair_block[p], r, pair_col[p]] = v


@wp.kernel
def forward_values(t: FrontTables, n_fronts: int, work: wp.array2d(dtype=wp.float32), cols: wp.array2d(dtype=wp.float32),
                   start: int, n_solution: int, solution0: int, first: int, n_words: int, y: wp.array2d(dtype=wp.float32)):
    """``dim = (B, n)``: ``y[i, (first + c) * n_words + w]`` for every eliminated word ``w`` of column ``c``:
    ``y_f = -(L_f^T e_f + Z_f s_f)`` from the stored ``L | Z`` in ``work`` and the column's solution in ``cols``
    (as ``gather_response`` reads it; ``solution0``: the workspace's first solution word)."""
    i, c = wp.tid()
    base = c * n_solution - start
    row = (first + c) * n_words - solution0
    for f in range(n_fronts):
        ne = t.front_ne[f]
        ns = t.front_ns[f]
        d0 = t.front_d[f]
        g0 = d0 + ne * ne
        sol = t.front_sol[f]
        s0 = t.front_sep[f]
        for r in range(ne):
            v = wp.float32(0.0)
            for k in range(r, ne):
                v += work[i, d0 + k * ne + r] * cols[i, base + sol + k]
            for a in range(ns):
                o = t.sep_off[s0 + a]
                if o >= 0:
                    v += work[i, g0 + r * ns + a] * cols[i, base + o]
            y[i, row + sol + r] = -v


@wp.kernel
def weighted_gram(y: wp.array2d(dtype=wp.float32), n_words: int, word_dof: wp.array(dtype=wp.int32),
                  weights: wp.array2d(dtype=wp.float32), twist: wp.array(dtype=wp.int32), out: wp.array4d(dtype=wp.float32)):
    """``dim = (B, bodies, 6, 6)``: ``out[i, k, a, b] = sum_w weights[i, word_dof[w]] y_(6k+a),w y_(6k+b),w``
    (zero for a body fixed to the world)."""
    i, k, a, b = wp.tid()
    v = wp.float32(0.0)
    if twist[6 * k] >= 0:
        ra = (6 * k + a) * n_words
        rb = (6 * k + b) * n_words
        for w in range(n_words):
            v += weights[i, word_dof[w]] * y[i, ra + w] * y[i, rb + w]
    out[i, k, a, b] = v


def split_words(solver) -> list[int]:
    """The dof of every eliminated solution word, in elimination order, for ``split=``.

    Raises:
        NotImplementedError: Where a front eliminates anything but joint tangents, or a joint before one
            of its descendants (Steel's per-joint terms are the children-first elimination's: ``br.order.tree``).
    """
    s = solver
    sym, u = s.symbolic, s.tangents
    robot, base = u.robot, sym.ranges[u.key].base
    order, dofs = {}, []
    for f in s.plan.fronts:
        for blk in f.eliminated:
            body = blk - base
            if sym.kinds[blk] != "tangent" or not 0 <= body < robot.n_bodies:
                raise NotImplementedError(f"Solver.response_blocks: split= needs fronts that eliminate joint tangents only; front "
                                          f"{f.index} eliminates {sym.label(blk)} (use br.order.tree)")
            order[body] = len(order)
            dofs.extend(robot.dof_start[body] + j for j in range(robot.dof_width[body]))
    for body, at in order.items():
        a = robot.parent[body]
        while a >= 0:
            if a in order and order[a] < at:
                raise NotImplementedError(f"Solver.response_blocks: split= needs every joint eliminated after its descendants, but "
                                          f"{sym.label(base + a)} comes before {sym.label(base + body)} (use br.order.tree)")
            a = robot.parent[a]
    return dofs


class ResponseBlocks:
    """The tables and buffers of one body list (see the module docstring)."""

    def __init__(self, solver, bodies: tuple[int, ...]):
        s = solver
        x = s.twists
        sym = s.symbolic
        offsets, self.width = s.rows.injection_offsets(as_slice(x))
        twist_words = s.rows.twists_table.numpy()
        at, twist, pair_block, pair_col = [], [], [], []
        for k, b in enumerate(bodies):
            blk = sym.block_id(x, b, 0)
            for j in range(6):
                at.append(offsets[blk] + j)
                twist.append(int(twist_words[b]))
                pair_block.append(k)
                pair_col.append(j)
        dev = s.device
        self.n_pairs = len(at)
        self.at, self.twist = ints(at, dev), ints(twist, dev)
        self.pair_block, self.pair_col = ints(pair_block, dev), ints(pair_col, dev)
        self.per_solve = max(1, min(s.columns, self.n_pairs))
        self.rhs = {}  # columns -> (B, columns x width) buffer of unit columns
        self.n_bodies = len(bodies)
        self.word_dof = self.y = None  # split=: built at the first call that asks

    def split_tables(self, solver):
        """The word -> dof table and the ``(B, n_pairs x words)`` forward values (allocated once)."""
        if self.y is None:
            dofs = split_words(solver)
            self.word_dof = ints(dofs, solver.device)
            self.y = wp.zeros((solver.B, self.n_pairs * len(dofs)), dtype=wp.float32, device=solver.device)
        return self.word_dof, self.y

    def buffer(self, solver, n: int):
        if n not in self.rhs:
            self.rhs[n] = wp.zeros((solver.B, n * self.width), dtype=wp.float32, device=solver.device)
        return self.rhs[n]


def response_blocks(solver, x, bodies=None, out=None, split=None, split_out=None):
    """``(A H^-1 A^T)_bb`` for each body of ``bodies`` (default: every body of ``x``), per instance, from
    the current factorization (``factor()`` or ``step()`` first) into ``out`` (float32,
    ``(B, len(bodies), 6, 6)``, in Newton's twist coordinates) and return it; with ``split`` (float32
    ``(B, n_dofs)`` per-dof weights, by reference) also the split blocks into ``split_out`` (same shape),
    returning ``(out, split_out)``; see the module docstring.

    Raises:
        ValueError: For twists other than the problem's, a problem with residual terms (``g != 0``), a
            body that is not in the robot, or ``out``, ``split`` or ``split_out`` of another shape or dtype.
        NotImplementedError: For twists with a frame axis, a solver compiled with ``resolve=False``, or
            ``split`` with a plan that does not eliminate the joints children first (``split_words``).
    """
    s = solver
    if x is not s.twists:
        raise ValueError("Solver.response_blocks: pass the twist set the problem was built on")
    if x.frames is not None:
        raise NotImplementedError("Solver.response_blocks: single-frame twists only (this twist set has a frame axis)")
    if not s.resolve:
        raise NotImplementedError("Solver.response_blocks: this solver was compiled with resolve=False (twists are not recovered); "
                                  "compile with resolve=True")
    residuals = [t.name for t in s.problem.terms if isinstance(t.term, Residual)]
    if residuals:
        raise ValueError(f"Solver.response_blocks: the problem has residual terms ({', '.join(residuals)}), so g != 0 and a solve "
                         f"is not the response operator alone; build the inertia problem from br.quadratic and br.damping terms")
    robot = x.robot
    bodies = tuple(range(robot.n_bodies)) if bodies is None else tuple(robot.body_index(b) for b in bodies)
    if not bodies:
        raise ValueError("Solver.response_blocks: bodies is empty")
    shape = (s.B, len(bodies), 6, 6)
    if out is None:
        out = wp.empty(shape, dtype=wp.float32, device=s.device)
    if tuple(out.shape) != shape or out.dtype != wp.float32:
        raise ValueError(f"Solver.response_blocks: out must be a float32 wp.array of shape {shape}, got {tuple(out.shape)}")
    if split is not None:
        if tuple(split.shape) != (s.B, robot.n_dofs) or split.dtype != wp.float32:
            raise ValueError(f"Solver.response_blocks: split must be a float32 wp.array of shape {(s.B, robot.n_dofs)} "
                             f"(a weight per instance and dof), got {tuple(split.shape)}")
        if split_out is None:
            split_out = wp.empty(shape, dtype=wp.float32, device=s.device)
        if tuple(split_out.shape) != shape or split_out.dtype != wp.float32:
            raise ValueError(f"Solver.response_blocks: split_out must be a float32 wp.array of shape {shape}, got {tuple(split_out.shape)}")
    elif split_out is not None:
        raise ValueError("Solver.response_blocks: split_out= goes with split= (the per-dof weights)")
    tables = s._response.get(bodies)
    if tables is None:
        tables = s._response[bodies] = ResponseBlocks(s, bodies)
    word_dof, y = tables.split_tables(s) if split is not None else (None, None)
    for first in range(0, tables.n_pairs, tables.per_solve):
        n = min(tables.per_solve, tables.n_pairs - first)
        rhs = tables.buffer(s, n)
        wp.launch(unit_columns, dim=(s.B, n, tables.width), device=s.device, inputs=[tables.at, first, tables.width, rhs])
        s.solve(rhs=rhs, on=x, columns=n)
        cols, start, n_solution = (s.column_solutions, s.workspace.solution, s.rows.n_solution) if n > 1 else (s.work, 0, 0)
        wp.launch(gather_response, dim=(s.B, n), device=s.device,
                  inputs=[cols, start, n_solution, tables.twist, tables.pair_block, tables.pair_col, first, out])
        if split is not None:
            wp.launch(forward_values, dim=(s.B, n), device=s.device,
                      inputs=[s.tables, len(s.plan.fronts), s.work, cols, start, n_solution, s.workspace.solution, first,
                              word_dof.shape[0], y])
    if split is None:
        return out
    wp.launch(weighted_gram, dim=(s.B, len(bodies), 6, 6), device=s.device,
              inputs=[y, word_dof.shape[0], word_dof, split, tables.twist, split_out])
    return out, split_out


KERNELS = (unit_columns, gather_response, forward_values, weighted_gram)
__all__ = ["response_blocks", "ResponseBlocks", "split_words", "KERNELS"]
