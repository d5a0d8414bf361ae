"""``br.DofRows``: a by-reference view of rows of a caller's dof array, selected per instance.

A contact solver keeps its Jacobian rows ``J`` (and wants ``Y = H^-1 J^T`` back) in its own arrays,
indexed through its own row tables. ``DofRows(array, rows, scale)`` names such rows without a copy:
column ``c`` of instance ``b`` is the row ``array[b, rows[b, c], :]``, ``n`` dof values (the tangent
set's dofs x frames, frame-major like ``Step.dofs``). ``Solver.solve(rhs=DofRows(...), on=u,
dofs=DofRows(...), active_columns=...)`` reads right-hand sides from and writes solutions into
them on the device. Pure Python; the arrays are only held, never read here.
"""

from __future__ import annotations

import numbers

import warp as wp


class DofRows:
    """Rows of a caller's float32 dof array, ``rows[b, c]`` selecting column ``c`` of instance ``b``.

    Args:
        array: float32 ``wp.array`` of shape ``(B, R, n)``: ``R`` rows of ``n`` dof values per
            instance (``n`` = dofs x frames of the tangent set, frame-major). Held by reference.
        rows: int32 ``wp.array`` of shape ``(B, K)`` on ``array``'s device: the row of ``array[b]``
            that column ``c`` reads or writes. Held by reference (change it between solves freely).
            The rows of a solve's active columns must lie in ``0 .. R - 1`` (not checked: the device
            reads them) and, for writing, be distinct per instance (else one of the writes wins, in
            no set order); entries of inactive columns are never read and may hold anything.
        scale: Multiplies what is read (as a right-hand side) or written (as solutions).

    Raises:
        ValueError: For an array or row table of another dtype, rank, instance count or device.
    """

    def __init__(self, array, rows, scale: float = 1.0):
        if not isinstance(array, wp.array) or array.dtype != wp.float32 or array.ndim != 3:
            raise ValueError(f"br.DofRows: array must be a float32 wp.array of shape (B, R, n) (R rows of n dof values per "
                             f"instance), got {_describe(array)}")
        if not isinstance(rows, wp.array) or rows.dtype != wp.int32 or rows.ndim != 2:
            raise ValueError(f"br.DofRows: rows must be an int32 wp.array of shape (B, K) (the row of column c of "
                             f"instance b), got {_describe(rows)}")
        if rows.shape[0] != array.shape[0]:
            raise ValueError(f"br.DofRows: rows has shape {tuple(rows.shape)} but array has {array.shape[0]} instances; "
                             f"rows must be ({array.shape[0]}, K)")
        if rows.shape[1] < 1:
            raise ValueError(f"br.DofRows: rows must select at least one column (shape (B, K), K >= 1), got {tuple(rows.shape)}")
        if str(rows.device) != str(array.device):
            raise ValueError(f"br.DofRows: rows is on {rows.device} but array on {array.device}; put both on one device")
        if isinstance(scale, bool) or not isinstance(scale, numbers.Real):
            raise ValueError(f"br.DofRows: scale must be a real number, got {scale!r}")
        self.array = array
        self.rows = rows
        self.scale = float(scale)

    @property
    def instances(self) -> int:
        return int(self.array.shape[0])

    @property
    def columns(self) -> int:
        """``K``: the columns the row table selects per instance."""
        return int(self.rows.shape[1])

    @property
    def width(self) -> int:
        """``n``: dof values per row."""
        return int(self.array.shape[2])

    @property
    def device(self):
        return self.array.device

    def __repr__(self) -> str:
        return f"DofRows(array {tuple(self.array.shape)}, rows {tuple(self.rows.shape)}, scale={self.scale})"


def _describe(value) -> str:
    if isinstance(value, wp.array):
        return f"a {wp.types.type_repr(value.dtype)} wp.array of shape {tuple(value.shape)}"
    return type(value).__name__
