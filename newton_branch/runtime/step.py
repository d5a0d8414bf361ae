"""``Step``: the solution of a solver's last ``step()`` or ``solve()``, read through its row tables."""

from __future__ import annotations

import warp as wp

from ..problem.blocksets import FreeBlockSet, TangentSet
from . import rows


class Step:
    """The solution of the last ``step()`` or ``solve()``; read it with ``dofs``, ``blocks`` (free blocks) and ``twists``.

    Attributes:
        columns: ``None`` for one right-hand side; else the column count of a multi-column solve.
    """

    def __init__(self, solver, columns: int | None = None):
        self.solver = solver
        self.columns = columns

    def _check_tangents(self, u, what: str) -> None:
        if not isinstance(u, TangentSet) or u is not self.solver.tangents:
            raise ValueError(f"Step.{what}: pass the tangent set the problem was built on")

    def dofs(self, u, out=None):
        """Write the step on the tangents ``u`` into ``out`` and return it.

        ``out``: float32, ``(B, [T,] n_dofs)``, or ``(B, columns, [T,] n_dofs)`` after a multi-column solve.
        """
        self._check_tangents(u, "dofs")
        return self._gather("dofs", self.solver.rows.dofs, ((u.frames,) if u.frames else ()) + (u.robot.n_dofs,), out)

    def blocks(self, o, out=None):
        """Write the step on the free blocks ``o`` (``br.blocks(w, ...)``) into ``out`` and return it.

        ``out``: float32, ``(B, [T,] count, w)``, or ``(B, columns, [T,] count, w)`` after a multi-column solve.
        """
        if not isinstance(o, FreeBlockSet):
            raise ValueError(f"Step.blocks: pass a free block set (br.blocks(...)), got {type(o).__name__}; read tangents with Step.dofs")
        return self._gather("blocks", self.solver.rows.block_words(o), ((o.frames,) if o.frames else ()) + (o.n_elements, o.width), out)

    def _gather(self, what: str, table, per: tuple, out):
        """The solution words ``table`` (absolute, ``(n,)``) of every column into ``out`` of shape
        ``(B, [columns,] *per)`` (allocated when ``None``)."""
        s = self.solver
        n = table.shape[0]
        shape = (s.B,) + ((self.columns,) if self.columns else ()) + per
        if out is None:
            out = wp.empty(shape, dtype=wp.float32, device=s.device)
        if tuple(out.shape) != shape or out.dtype != wp.float32:
            raise ValueError(f"Step.{what}: out must be a float32 wp.array of shape {shape}, got {tuple(out.shape)}")
        if self.columns:
            wp.launch(rows.gather_columns, dim=(s.B, self.columns, n), device=s.device,
                      inputs=[s.column_solutions, table, s.workspace.solution, s.rows.n_solution, out.reshape((s.B, self.columns, n))])
        else:
            wp.launch(rows.gather_dofs, dim=(s.B, n), device=s.device, inputs=[s.work, table, out.reshape((s.B, n))])
        return out

    def dof_words(self, u):
        """The step on the tangents ``u`` where it lies, without a copy: ``(work, table)`` with dof ``k`` of
        instance ``i`` (frame-major, as ``dofs``) at ``work[i, table[k]]``; ``work`` is the solver's
        float32 ``(B, words)`` workspace view, ``table`` an int32 ``wp.array``. For kernels that consume
        the step in place (saving ``dofs``' launch); valid until the next ``step()`` or ``solve()``.
        One right-hand side only."""
        if self.columns:
            raise NotImplementedError("Step.dof_words: read a multi-column solve with Step.dofs")
        self._check_tangents(u, "dof_words")
        return self.solver.work, self.solver.rows.dofs

    def decrement_words(self):
        """``(work, table)``: the forward-substitution vector ``y = L^-1 h`` of the last factorization,
        in place (``work[i, table[k]]``, every front's eliminated rows), so that ``|y|^2 = h^T H^-1 h``
        per instance; ``h`` is ``g`` after ``step()``, ``g + A^T v`` after ``solve()``. One right-hand
        side only; valid until the next ``step()`` or ``solve()``."""
        if self.columns:
            raise NotImplementedError("Step.decrement_words: one right-hand side only (columns=1)")
        return self.solver.work, self.solver.rows.decrement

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
        wp.launch(rows.sum_squares, dim=s.B, device=s.device, inputs=[work, table, out])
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
        if x is not s.twists:
            raise ValueError("Step.twists: pass the twist set the problem was built on")
        n = x.n_frames * x.robot.n_bodies
        shape = (s.B,) + ((x.frames,) if x.frames else ()) + (x.robot.n_bodies,)
        if out is None:
            out = wp.empty(shape, dtype=wp.spatial_vector, device=s.device)
        if tuple(out.shape) != shape or out.dtype != wp.spatial_vector:
            raise ValueError(f"Step.twists: out must be a wp.spatial_vector array of shape {shape}, got {tuple(out.shape)}")
        wp.launch(rows.gather_twists, dim=(s.B, n), device=s.device, inputs=[s.work, s.rows.twists_table, out.reshape((s.B, n))])
        return out
