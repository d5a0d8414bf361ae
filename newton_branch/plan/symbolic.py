"""The symbolic view of a problem: numbered blocks, exact relations and sources. Pure Python.

``of(problem)`` produces a ``SymbolicProblem`` from a ``br.Problem``'s term specs; the planner works
on it alone, so planning touches no array and imports no Warp.

Block ids: every block set bound by the problem gets a contiguous id range, frame-major
(``id = base + frame * n_elements + element``). A twist set's ranges follow its tangent set's.

A *source* is one quadratic stored in a slot in its own coordinates (one per term and sample): its
*entries* ``(slot_lo, slot_hi, block, col_lo, col_hi, chain)`` say that slot coordinates
``slot_lo:slot_hi`` are coordinates ``col_lo:col_hi`` of ``block`` (``chain`` 0: no factor yet;
the planner's SUBSTITUTE grows chains).
"""

from __future__ import annotations

import bisect
import hashlib
from dataclasses import dataclass, field

from ..problem.blocksets import BlockSlice, SetInfo, TwistSet, symbolic_slice
from ..problem.termspec import TermSpec


@dataclass(frozen=True)
class SetRange:
    """The id range of one block set: ids ``base + frame * n_elements + element``."""

    set: SetInfo
    base: int
    n_elements: int
    n_frames: int


@dataclass
class SymbolicProblem:
    """Numbered blocks, relations and sources of a problem (see the module docstring).

    Attributes:
        instances: The instance count ``B`` shared by every block set; widths: coordinates per block.
        kinds: ``"tangent"``, ``"twist"`` or ``"free"`` per block.
        ranges: Id range of every bound block set, keyed by the set's ``key`` (with its ``SetInfo``: no arrays).
        twist_parent: Per block, the parent twist block of a twist (-1: world, or not a twist).
        twist_tangent: Per block, the tangent block ``u_b`` of a twist (-1: none, ``d_b = 0``).
        twist_body: Per block, ``(twist set key, body)`` of a twist, else ``None``.
        terms: The bound terms' specs, in ``Problem.add`` order, over ``SetInfo`` slices (no arrays).
        src_term, src_sample, src_width: Per source, its term, its sample (or block) in the term, its slot width.
        src_entries: Entries of every source, a tuple of 6-tuples (see the module docstring).
        term_sources: ``(start, end)`` source-id range of every term (sources are numbered term by term).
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

    @property
    def n_blocks(self) -> int:
        return len(self.widths)

    @property
    def n_sources(self) -> int:
        return len(self.src_width)

    def block_id(self, s, element: int, frame: int) -> int:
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

    def structure_hash(self, instances: bool = True) -> str:
        """A hex digest of the structure planning reads: instances, blocks (widths, kinds, frames,
        relations, the articulations' topology, frame changes) and sources (terms' kinds and rows,
        slot widths, recipes). Two problems with equal hashes have the same plans, whatever their
        arrays, term names or residual functions; block-set identities do not enter it.
        ``instances=False``: the same without the instance count (one structure at every batch size,
        the tuning cache's key)."""
        key = "_hash" if instances else "_hash_any_batch"
        if key not in self.__dict__:
            sets = {key: i for i, key in enumerate(sorted(self.ranges, key=lambda k: self.ranges[k].base))}
            described = []
            for key, i in sets.items():
                r = self.ranges[key]
                robot = getattr(r.set, "robot", None)
                topology = None if robot is None else (robot.parent, robot.dof_width, robot.dof_start)
                described.append((i, r.set.kind, r.base, r.n_elements, r.n_frames, r.set.frames is None, topology,
                                  getattr(r.set, "has_frame_change", False)))
            text = repr((self.instances if instances else None, tuple(self.widths), tuple(self.kinds), tuple(described), tuple(self.twist_parent),
                         tuple(self.twist_tangent), tuple(None if b is None else (sets[b[0]], b[1]) for b in self.twist_body),
                         tuple((t.kind, t.rows, t.stored) for t in self.terms), tuple(self.src_term), tuple(self.src_sample),
                         tuple(self.src_width), tuple(self.src_entries), tuple(self.term_sources)))
            self.__dict__[key] = hashlib.sha256(text.encode()).hexdigest()
        return self.__dict__[key]

    def set_name(self, block: int) -> str:
        r = self._range_of(block)
        return r.set.name if r is not None else "?"


def of(problem) -> SymbolicProblem:
    """The planner's view of a ``br.Problem`` (cached on the problem until its next ``add``).

    Raises:
        ValueError: For a problem without terms.
    """
    terms = problem.terms
    if not terms:
        raise ValueError("the problem has no terms; add residual, quadratic or damping terms first")
    cached = getattr(problem, "_symbolic_view", None)
    if cached is None or cached[0] != len(terms):  # terms are only ever appended
        cached = problem._symbolic_view = (len(terms), build(problem.instances, [t.spec for t in terms]))
    return cached[1]


def build(instances: int, terms: list[TermSpec]) -> SymbolicProblem:
    """Number the blocks of every set the terms bind and emit one source per term sample. The view
    keeps ``SetInfo`` snapshots of the sets and slices, never the sets (or their arrays)."""
    infos = {}  # key -> SetInfo, tangent sets before their twists
    for term in terms:
        for sl in term.samples:
            if isinstance(sl.base, TwistSet):
                infos.setdefault(sl.base.tangents.key, SetInfo.of(sl.base.tangents))
            infos.setdefault(sl.base.key, SetInfo.of(sl.base))
    specs = [TermSpec(t.name, t.kind, t.rows, tuple(symbolic_slice(sl) for sl in t.samples), t.stored) for t in terms]
    sym = SymbolicProblem(instances=instances, terms=specs)
    for info in infos.values():
        if info.kind == "twist":
            if info.tangents_key not in infos:
                raise ValueError(f"symbolic.build: the tangents of twist set {info.name!r} are not among the terms' block sets")
            _register(sym, infos[info.tangents_key])
        _register(sym, info)
    for r in list(sym.ranges.values()):
        if r.set.kind == "twist":
            _relate_twists(sym, r)
    for ti, term in enumerate(specs):
        start = sym.n_sources
        if term.kind in ("residual", "coupling"):  # a source per sample over the term's slices, one entry each
            _residual_sources(sym, ti, term)
        else:
            _block_sources(sym, ti, term.samples[0])
        sym.term_sources.append((start, sym.n_sources))
    return sym


def _register(sym: SymbolicProblem, s: SetInfo):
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
    x = r.set
    robot = x.robot
    ur = sym.ranges[x.tangents_key]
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
