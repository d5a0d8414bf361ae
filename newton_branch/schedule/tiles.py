"""Front classes on shared-memory tiles (BLOCK workers): plain or split factor, and the bytes per block.

A class whose plain tile factor (``D | G | C`` and ``[h; c]`` in shared memory at once) exceeds the
budget runs as a *split factor*: ``L`` and ``Z`` first, then the Schur update over contiguous row
blocks of ``C``, so a block needs only its widest step. Pure Python.
"""

from __future__ import annotations

from dataclasses import dataclass

TILE_ALIGN_BYTES = 16  # Warp aligns every shared tile allocation


def _tile_bytes(words: int) -> int:
    b = 4 * words
    return -(-b // TILE_ALIGN_BYTES) * TILE_ALIGN_BYTES


@dataclass(frozen=True)
class TileLayout:
    """How one front class ``(n_e; n_s)`` runs on tiles in shared memory under a budget.

    Attributes:
        n_e, n_s: The class's widths.
        split: False: the plain factor holds ``D | G | C`` and ``[h; c]`` in shared memory at once.
            True: a split factor; first ``D | G`` and ``[h; c]`` (``L``, ``Z``, ``y``, ``m``), then the
            Schur update ``C <- C - Z^T Z`` over contiguous row blocks of ``C``, each with ``Z``.
        row_blocks: ``(first row, rows)`` of each Schur row block of ``C`` (split only).
        bytes: Shared memory per block: the widest step.
    """

    n_e: int
    n_s: int
    split: bool
    row_blocks: tuple[tuple[int, int], ...]
    bytes: int


def tile_layout(n_e: int, n_s: int, budget: int) -> TileLayout:
    """The plain tile factor of class ``(n_e; n_s)`` if it fits ``budget`` bytes of shared memory per
    block, else its split factor with the largest Schur row blocks that fit.

    Raises:
        ValueError: If not even the split factor's widest step fits (naming the class and bytes).
    """
    n = n_e + n_s
    plain = _tile_bytes(n_e * n_e + n_e * n_s + n_s * n_s) + _tile_bytes(n)
    if plain <= budget:
        return TileLayout(n_e, n_s, False, (), plain)
    first = _tile_bytes(n_e * n_e + n_e * n_s) + _tile_bytes(n)  # L, Z and the right-hand side
    rows = min(n_s, max(1, (n_e * n_e + n) // max(n_s, 1)))  # a Schur step no wider than the first
    while rows > 1 and _tile_bytes(n_e * n_s) + _tile_bytes(rows * n_s) > budget:
        rows -= 1
    schur = _tile_bytes(n_e * n_s) + _tile_bytes(rows * n_s)
    if first > budget or schur > budget:
        raise ValueError(
            f"front class ({n_e}; {n_s}): its tile factor needs {plain} B of shared memory per block and its split "
            f"factor {max(first, schur)} B, more than the budget of {budget} B; use a THREAD or LANES schedule "
            f"(serial, levels, paths, instance_blocks) or a plan with smaller fronts"
        )
    blocks = tuple((r, min(rows, n_s - r)) for r in range(0, n_s, rows))
    return TileLayout(n_e, n_s, True, blocks, max(first, schur))
