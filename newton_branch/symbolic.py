"""The symbolic view of a problem: numbered blocks, exact relations and sources. Pure Python.

``Problem.symbolic()`` produces a ``SymbolicProblem``; the planner works on it alone, so planning
touches no array and imports no Warp.

Block ids: every block set bound by the problem gets a contiguous id range, frame-major
(``id = base + frame * n_elements + element``). A twist set's ranges follow its tangent set's.

A *source* is one quadratic stored in a slot in its own coordinates (one per term and sample): its
*entries* ``(slot_lo, slot_hi, block, col_lo, col_hi, chain)`` say that slot coordinates
``slot_lo:slot_hi`` are coordinates ``col_lo:col_hi`` of ``block`` (``chain`` 0: no factor yet;
the planner's SUBSTITUTE grows chains).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field

from .blocksets import BlockSet, BlockSlice, TwistSet


@dataclass(frozen=True)
class TermSpec:
    """What the symbolic view needs of one bound term.

    Attributes:
        name: Term name for reports and errors.
        kind: ``"residual"``, ``"quadratic"`` or ``"damping"``.
        rows: Residual rows per sample (0 for quadratic and damping terms).
        samples: One ``BlockSlice`` per sample argument, all with the same number of samples; a
            quadratic or damping term has one, and yields one source per block of it.
        stored: Whether the term keeps a slot of its own (residuals) or reads its coefficients by
            reference (quadratic, damping).
    """

    name: str
    kind: str
    rows: int
    samples: tuple[BlockSlice, ...]
    stored: bool = True


@dataclass(frozen=True)
class SetRange:
    set: BlockSet
    base: int
    n_elements: int
    n_frames: int


@dataclass
class SymbolicProblem:
    """Numbered blocks, relations and sources of a problem (see the module docstring).

    Attributes:
        instances: The instance count ``B`` shared by every block set.
        widths: Coordinates per block.
        kinds: ``"tangent"``, ``"twist"`` or ``"free"`` per block.
        ranges: Id range of every bound block set, keyed by the set's ``key``.
        twist_parent: Per block, the parent twist block of a twist (-1: world, or not a twist).
        twist_tangent: Per block, the tangent block ``u_b`` of a twist (-1: none, ``d_b = 0``).
        twist_body: Per block, ``(twist set key, body)`` of a twist, else ``None``.
        terms: The bound terms, in ``Problem.add`` order.
        src_term: Term index of every source.
        src_sample: Sample (or block) index of every source within its term.
        src_width: Slot width of every source.
        src_entries: Entries of every source, a tuple of 6-tuples (see the module docstring).
        term_sources: ``(start, end)`` source-id range of every term (sources are numbered term by term).
        bound: The problem's bound terms (opaque here; the code generator reads their arrays).
    """

    instances: int
    widths: list = field(default_factory=list)
    kinds: list = field(default_factory=list)
    ranges: dict = field(default_factory=dict)
    twist_parent: list = field(default_factory=list)
    twist_tangent: list = field(default_factory=list)
    twist_body: list = field(default_factory=list)
    terms: list = field(default_factory=list)
    src_term: list = field(default_factory=list)
    src_sample: list = field(default_factory=list)
    src_width: list = field(default_factory=list)
    src_entries: list = field(default_factory=list)
    term_sources: list = field(default_factory=list)
    bound: tuple = ()

    @property
    def n_blocks(self) -> int:
        return len(self.widths)

    @property
    def n_sources(self) -> int:
        return len(self.src_width)

    def block_id(self, s: BlockSet, element: int, frame: int) -> int:
        r = self.ranges[s.key]
        return r.base + frame * r.n_elements + element

    def block_ids(self, sl: BlockSlice) -> list[list[int]]:
        """Block ids of a slice as ``[frame][element]``; a dof slice gives its bodies' tangent blocks."""
        r = self.ranges.get(sl.base.key)
        if r is None:
            raise KeyError(sl.base.key)
        if sl.kind == "dof":
            body = [sl.base.robot.dof_body[i][0] for i in sl.elements]
            return [[r.base + t * r.n_elements + b for b in body] for t in sl.frames]
        return [[r.base + t * r.n_elements + e for e in sl.elements] for t in sl.frames]

    def _range_of(self, block: int) -> SetRange | None:
        bases = self.__dict__.get("_bases")
        if bases is None or len(bases[0]) != len(self.ranges):
            rs = sorted(self.ranges.values(), key=lambda r: r.base)
            bases = self.__dict__["_bases"] = ([r.base for r in rs], rs)
        i = bisect.bisect_right(bases[0], block) - 1
        if i < 0:
            return None
        r = bases[1][i]
        return r if block < r.base + r.n_elements * r.n_frames else None

    def label(self, block: int) -> str:
        """Readable block name such as ``u[left_wrist_yaw_link]@7``."""
        r = self._range_of(block)
        if r is None:
            return f"block{block}"
        t, e = divmod(block - r.base, r.n_elements)
        text = f"{r.set.name}[{r.set.element_label(e)}]"
        return f"{text}@{t}" if r.set.frames is not None else text

    def set_name(self, block: int) -> str:
        r = self._range_of(block)
        return r.set.name if r is not None else "?"


def build(instances: int, terms: list[TermSpec]) -> SymbolicProblem:
    """Number the blocks of every set the terms bind and emit one source per term sample."""
    sym = SymbolicProblem(instances=instances, terms=list(terms))
    for term in terms:
        for sl in term.samples:
            base = sl.base
            if isinstance(base, TwistSet):
                _register(sym, base.tangents)
            _register(sym, base)
    for r in list(sym.ranges.values()):
        if isinstance(r.set, TwistSet):
            _relate_twists(sym, r)
    for ti, term in enumerate(terms):
        start = sym.n_sources
        if term.kind == "residual":
            _residual_sources(sym, ti, term)
        else:
            _block_sources(sym, ti, term.samples[0])
        sym.term_sources.append((start, sym.n_sources))
    return sym


def _register(sym: SymbolicProblem, s: BlockSet):
    if s.key in sym.ranges:
        return
    base = len(sym.widths)
    sym.ranges[s.key] = SetRange(s, base, s.n_elements, s.n_frames)
    widths = [s.element_width(e) for e in range(s.n_elements)]
    for _ in range(s.n_frames):
        sym.widths.extend(widths)
    count = s.n_elements * s.n_frames
    sym.kinds.extend([s.kind] * count)
    sym.twist_parent.extend([-1] * count)
    sym.twist_tangent.extend([-1] * count)
    sym.twist_body.extend([None] * count)


def _relate_twists(sym: SymbolicProblem, r: SetRange):
    x: TwistSet = r.set
    robot = x.robot
    ur = sym.ranges[x.tangents.key]
    parent = [p if p >= 0 else None for p in robot.parent]
    bodies = [(x.key, b) for b in range(r.n_elements)]
    for t in range(r.n_frames):
        xb, ub = r.base + t * r.n_elements, ur.base + t * ur.n_elements
        lo, hi = xb, xb + r.n_elements
        sym.twist_parent[lo:hi] = [-1 if p is None else xb + p for p in parent]
        sym.twist_tangent[lo:hi] = [ub + b if d else -1 for b, d in enumerate(robot.dof_width)]
        sym.twist_body[lo:hi] = bodies


def _residual_sources(sym: SymbolicProblem, ti: int, term: TermSpec):
    per_arg = []
    width = 0
    for sl in term.samples:
        ids = [blk for row in sym.block_ids(sl) for blk in row]
        if sl.kind == "dof":
            cols = [sl.base.robot.dof_body[i][1] for i in sl.elements] * len(sl.frames)
            w = 1
        else:
            w = sl.owner.element_width(sl.elements[0])
            cols = [0] * len(ids)
        per_arg.append((width, width + w, ids, cols, w))
        width += w
    per_arg_entries = [[(lo, hi, blk, c, c + w, 0) for blk, c in zip(ids, cols)] for lo, hi, ids, cols, w in per_arg]
    _add_sources(sym, ti, width, list(zip(*per_arg_entries)))


def _block_sources(sym: SymbolicProblem, ti: int, sl: BlockSlice):
    ids = [blk for row in sym.block_ids(sl) for blk in row]
    if sl.kind == "dof":
        cols = [sl.base.robot.dof_body[i][1] for i in sl.elements] * len(sl.frames)
        entries = [((0, 1, blk, c, c + 1, 0),) for blk, c in zip(ids, cols)]
        _add_sources(sym, ti, 1, entries)
        return
    widths = sym.widths
    entries = [((0, widths[blk], blk, 0, widths[blk], 0),) for blk in ids if widths[blk]]
    _add_sources(sym, ti, [e[0][1] for e in entries], entries)


def _add_sources(sym, ti, width, entries):
    n = len(entries)
    sym.src_term.extend([ti] * n)
    sym.src_sample.extend(range(n))
    sym.src_width.extend(width if isinstance(width, list) else [width] * n)
    sym.src_entries.extend(entries)


def block_term_sources(sl):
    """The sources of a damping or quadratic term on ``sl``, in source order (as ``build`` numbers them).

    Returns ``([(frame position, element position, coordinate indices)], coordinates per frame)``;
    coordinates count dofs for tangent and dof slices and blocks for free blocks and twists."""
    out = []
    if sl.kind == "dof":
        for fi in range(len(sl.frames)):
            out.extend((fi, e, [e]) for e in range(len(sl.elements)))
        return out, len(sl.elements)
    acc, per = 0, []
    for e in sl.elements:
        w = sl.owner.element_width(e)
        per.append((w, list(range(acc, acc + w))))
        acc += w
    for fi in range(len(sl.frames)):
        for k, (w, coords) in enumerate(per):
            if w:
                out.append((fi, k, coords if sl.kind == "tangent" else [k]))
    return out, acc if sl.kind == "tangent" else len(sl.elements)
