"""Response blocks ``(A H^-1 A^T)_bb`` of a solver's current factorization (``Solver.response_blocks``).

``A`` maps the unknowns to the body twists (``x = A z``, eq. 1), so ``(A H^-1 A^T)_bb`` is the twist
response of body ``b`` to a unit wrench on ``b``: with an inertia problem ``H = M(q) + diag(R)`` the 6x6
blocks a contact solver's propagation needs. Column ``j`` of body ``b``'s block is ``-x_b`` of the solve
``z = -H^-1 A^T e_bj`` (``g = 0``: the problem has no residual terms), so the blocks come from the
response operator ``Solver.solve(rhs=, on=x)`` on the stored factors: 6 right-hand sides per body, as many
per sweep as the solver was compiled for (``columns=``, ``rhs_tile=``), then one gather launch per sweep.
The unit right-hand sides are written on the device and every buffer is allocated at the first call
for a body list, so later calls are capturable.
"""

from __future__ import annotations

import warp as wp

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

    def buffer(self, solver, n: int):
        if n not in self.rhs:
            self.rhs[n] = wp.zeros((solver.B, n * self.width), dtype=wp.float32, device=solver.device)
        return self.rhs[n]


def response_blocks(solver, x, bodies=None, out=None):
    """``(A H^-1 A^T)_bb`` for each body of ``bodies`` (default: every body of ``x``), per instance, from
    the current factorization (``factor()`` or ``step()`` first) into ``out`` (float32,
    ``(B, len(bodies), 6, 6)``, in Newton's twist coordinates) and return it; see the module docstring.

    Raises:
        ValueError: For twists other than the problem's, a problem with residual terms (``g != 0``), a
            body that is not in the robot, or ``out`` of another shape or dtype.
        NotImplementedError: For twists with a frame axis, or a solver compiled with ``resolve=False``.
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
    tables = s._response.get(bodies)
    if tables is None:
        tables = s._response[bodies] = ResponseBlocks(s, bodies)
    for first in range(0, tables.n_pairs, tables.per_solve):
        n = min(tables.per_solve, tables.n_pairs - first)
        rhs = tables.buffer(s, n)
        wp.launch(unit_columns, dim=(s.B, n, tables.width), device=s.device, inputs=[tables.at, first, tables.width, rhs])
        s.solve(rhs=rhs, on=x, columns=n)
        cols, start, n_solution = (s.column_solutions, s.workspace.solution, s.rows.n_solution) if n > 1 else (s.work, 0, 0)
        wp.launch(gather_response, dim=(s.B, n), device=s.device,
                  inputs=[cols, start, n_solution, tables.twist, tables.pair_block, tables.pair_col, first, out])
    return out


KERNELS = (unit_columns, gather_response)
__all__ = ["response_blocks", "ResponseBlocks", "KERNELS"]
