"""Response blocks ``(A H^-1 A^T)_bb`` of a solver's current factorization (``Solver.response_blocks``).

``A`` maps the unknowns to the body twists (``x = A z``, eq. 1), so ``(A H^-1 A^T)_bb`` is the twist
response of body ``b`` to a unit wrench on ``b`` (with ``H = M(q) + diag(R)`` the 6x6 blocks a contact
solver's propagation needs): column ``j`` is ``-x_b`` of ``z = -H^-1 A^T e_bj`` (``g = 0``), so the blocks
come from ``Solver.solve``'s sweeps on the stored factors, 6 right-hand sides per body, as many per sweep as
compiled (``columns=``, ``rhs_tile=``), then one gather launch per sweep; buffers are allocated at the first
call, so later calls are capturable. The bodies are per-instance slots on the device (a host list: the same
slots everywhere; ``count=``: instance ``i``'s first ``count[i]``, whose other columns the sweeps skip).
*Split* blocks (``split=``, Steel's mass splitting): with the joints eliminated children first (the tree
order), ``(A H^-1 A^T)_bb = sum_f y_f y_f^T`` over the joints' forward-substitution values ``y_f = L_f^-1 h_f``
(Steel's per-joint ``u_j^T D_j^-1 u_j``), read back as ``y_f = -(L_f^T e_f + Z_f s_f)`` from each column's
solution and the stored factors (every schedule); the split block is ``sum_w weight_w y_w y_w^T``.
"""

from __future__ import annotations

import warp as wp

from ..codegen.fronts import FrontTables
from ..problem.blocksets import as_slice
from ..problem.terms import Residual
from .storage import ints

wp.set_module_options({"enable_backward": False})  # forward-only: no adjoint code to compile


@wp.kernel
def unit_columns(slots: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32), body_word: wp.array(dtype=wp.int32),
                 first: int, n: int, width: int, out: wp.array2d(dtype=wp.float32), active: wp.array(dtype=wp.int32)):
    """``dim = (B, n, width)``: column ``c`` (pair ``p = first + c``: slot ``p // 6``, basis ``p % 6``) holds 1 at
    word ``body_word[slots[i, p // 6]] + p % 6`` where the slot is one of the instance's ``count[i]``;
    ``active[i]``: how many of the batch's ``n`` columns those are."""
    i, c, w = wp.tid()
    p = first + c
    slot = p // 6
    v = wp.float32(0.0)
    if slot < count[i]:
        if w == body_word[slots[i, slot]] + p % 6:
            v = wp.float32(1.0)
    out[i, c * width + w] = v
    if c == 0 and w == 0:
        active[i] = wp.clamp(6 * count[i] - first, 0, n)


@wp.kernel
def gather_response(cols: wp.array2d(dtype=wp.float32), start: int, n_solution: int, twist: wp.array(dtype=wp.int32),
                    slots: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32), first: int, out: wp.array4d(dtype=wp.float32)):
    """``dim = (B, n)``: ``out[i, slot, :, basis] = -x_b`` of column ``c`` (pair ``p = first + c``), ``x_b`` at
    words ``twist[b] ..`` (``b = slots[i, slot]``) of that column's solution (zero where ``twist[b] < 0``: a body
    fixed to the world); slots past ``count[i]`` untouched. ``cols``: the kept column solutions (or the
    workspace, with ``start = n_solution = 0``)."""
    i, c = wp.tid()
    p = first + c
    slot = p // 6
    if slot < count[i]:
        o = twist[slots[i, slot]]
        for r in range(6):
            v = wp.float32(0.0)
            if o >= 0:
                v = -cols[i, c * n_solution + o + r - start]
            out[i, slot, r, p % 6] = v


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
def weighted_gram(y: wp.array2d(dtype=wp.float32), n_words: int, word_dof: wp.array(dtype=wp.int32), weights: wp.array2d(dtype=wp.float32),
                  twist: wp.array(dtype=wp.int32), slots: wp.array2d(dtype=wp.int32), count: wp.array(dtype=wp.int32),
                  out: wp.array4d(dtype=wp.float32)):
    """``dim = (B, slots, 6, 6)``: ``out[i, k, a, b] = sum_w weights[i, word_dof[w]] y_(6k+a),w y_(6k+b),w`` for the
    instance's ``count[i]`` slots (zero for a body fixed to the world; later slots untouched)."""
    i, k, a, b = wp.tid()
    if k < count[i]:
        v = wp.float32(0.0)
        if twist[slots[i, k]] >= 0:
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
    """The tables and buffers of ``n_slots`` body slots per instance (see the module docstring)."""

    def __init__(self, solver, n_slots: int):
        s = solver
        x = s.twists
        sym, dev = s.symbolic, s.device
        offsets, self.width = s.rows.injection_offsets(as_slice(x))
        self.body_word = ints([offsets[sym.block_id(x, b, 0)] for b in range(x.robot.n_bodies)], dev)
        self.twist = ints([int(w) for w in s.rows.twists_table.numpy()], dev)
        self.n_slots, self.n_pairs = n_slots, 6 * n_slots
        self.per_solve = max(1, min(s.columns, self.n_pairs))
        self.rhs = {}  # columns -> (B, columns x width) buffer of unit columns
        self.active = wp.zeros(s.B, dtype=wp.int32, device=dev)  # a batch's columns per instance (unit_columns)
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


def response_blocks(solver, x, bodies=None, out=None, split=None, split_out=None, count=None):
    """``(A H^-1 A^T)_bb`` for each body of ``bodies`` (default: every body of ``x``; or int32 ``(B, P)`` slots of
    body indices on the device, of which ``count[i]`` (int32 ``(B,)``) are instance ``i``'s), per instance, from
    the current factorization (``factor()`` or ``step()`` first) into ``out`` (float32, ``(B, P, 6, 6)``, in
    Newton's twist coordinates) and return it; with ``split`` (float32 ``(B, n_dofs)`` per-dof weights, by
    reference) also the split blocks into ``split_out`` (same shape), returning ``(out, split_out)``.

    Raises:
        ValueError: For twists other than the problem's, a problem with residual terms (``g != 0``), a body
            not in the robot, slots without ``count`` (or ``count`` without slots), or an array of another shape.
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
    slots, count = _slots(s, robot, bodies, count)
    shape = (s.B, slots.shape[1], 6, 6)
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
    tables = s._response.get(shape[1])
    if tables is None:
        tables = s._response[shape[1]] = ResponseBlocks(s, shape[1])
    word_dof, y = tables.split_tables(s) if split is not None else (None, None)
    for first in range(0, tables.n_pairs, tables.per_solve):
        n = min(tables.per_solve, tables.n_pairs - first)
        rhs = tables.buffer(s, n)
        wp.launch(unit_columns, dim=(s.B, n, tables.width), device=s.device,
                  inputs=[slots, count, tables.body_word, first, n, tables.width], outputs=[rhs, tables.active])
        s.sweep(rhs, x, tables.width, n, tables.active)
        cols, start, n_solution = (s.column_solutions, s.workspace.solution, s.rows.n_solution) if n > 1 else (s.work, 0, 0)
        wp.launch(gather_response, dim=(s.B, n), device=s.device,
                  inputs=[cols, start, n_solution, tables.twist, slots, count, first, out])
        if split is not None:
            wp.launch(forward_values, dim=(s.B, n), device=s.device,
                      inputs=[s.tables, len(s.plan.fronts), s.work, cols, start, n_solution, s.workspace.solution, first,
                              word_dof.shape[0], y])
    if split is None:
        return out
    wp.launch(weighted_gram, dim=shape, device=s.device,
              inputs=[y, word_dof.shape[0], word_dof, split, tables.twist, slots, count, split_out])
    return out, split_out


def _slots(s, robot, bodies, count):
    """``(slots, count)`` on the device: given (validated) or, for a host body list, built once per list."""
    if isinstance(bodies, wp.array):
        if count is None:
            raise ValueError("Solver.response_blocks: bodies given as device slots (B, P) need count= (int32 (B,): slots in use)")
        for name, a, nd in (("bodies", bodies, 2), ("count", count, 1)):
            if not isinstance(a, wp.array) or a.dtype != wp.int32 or a.ndim != nd or a.shape[0] != s.B or str(a.device) != str(s.device):
                raise ValueError(f"Solver.response_blocks: {name} must be an int32 wp.array of shape ({s.B}{', P' if nd == 2 else ''},) "
                                 f"on {s.device}, got {_describe(a)}")
        if bodies.shape[1] < 1:
            raise ValueError("Solver.response_blocks: bodies (device slots) must have at least one slot")
        return bodies, count
    if count is not None:
        raise ValueError("Solver.response_blocks: count= goes with bodies given as device slots (an int32 wp.array (B, P))")
    key = tuple(range(robot.n_bodies)) if bodies is None else tuple(robot.body_index(b) for b in bodies)
    if not key:
        raise ValueError("Solver.response_blocks: bodies is empty")
    if key not in s._response_slots:
        s._response_slots[key] = (wp.array([list(key)] * s.B, dtype=wp.int32, device=s.device),
                                  wp.full(s.B, len(key), dtype=wp.int32, device=s.device))
    return s._response_slots[key]


def _describe(a) -> str:
    return f"{wp.types.type_repr(a.dtype)} of shape {tuple(a.shape)} on {a.device}" if isinstance(a, wp.array) else type(a).__name__


KERNELS = (unit_columns, gather_response, forward_values, weighted_gram)
__all__ = ["response_blocks", "ResponseBlocks", "split_words", "KERNELS"]
