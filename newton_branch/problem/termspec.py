"""What the planner needs of one bound term: its kind, rows and sample slices. Pure Python.

``Problem.add`` records one ``TermSpec`` per term; ``plan.symbolic.build`` numbers blocks and
sources from them, so planning reads no array.
"""

from __future__ import annotations

from dataclasses import dataclass

from .blocksets import BlockSlice


@dataclass(frozen=True)
class TermSpec:
    """What the symbolic view needs of one bound term.

    Attributes:
        name: Term name for reports and errors.
        kind: ``"residual"``, ``"quadratic"``, ``"coupling"`` or ``"damping"``.
        rows: Residual rows per sample (0 for quadratic and damping terms).
        samples: One ``BlockSlice`` per sample argument, all with the same number of samples; a
            quadratic or damping term has one, and yields one source per block of it; a coupling
            term has two (``a``, ``b``) and yields one two-entry source per pair.
        stored: Whether the term keeps a slot of its own (residuals) or reads its coefficients by
            reference (quadratic, coupling, damping).
    """

    name: str
    kind: str
    rows: int
    samples: tuple[BlockSlice, ...]
    stored: bool = True
