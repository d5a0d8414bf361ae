"""The immutable elimination plan: fronts, classes, messages, recipes, recoveries and storage layout.

A ``Plan`` is what the code generator lowers; nothing in it is decided again later. Pure Python.

Conventions (per instance, float32 words):
  * front ``f`` owns the segments ``D | G | C`` (``n_e x n_e``, ``n_e x n_s``, ``n_s x n_s``,
    row-major) of one flat array, overwritten by ``L | Z | M_f``, and a right-hand-side slab of
    ``n_e + n_s`` words per column;
  * every residual source owns a slot ``J~^T J~ | J~^T r~ | r~`` (``w x w``, ``w``, ``rows``);
    quadratic and damping terms read their coefficients by reference and own none;
  * every unknown block owns its solution, every substituted twist its recovered value (6).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from ..units import FLOAT_BYTES
from .gc_pause import no_gc
from .report import PlanReport


@dataclass(frozen=True)
class Front:
    """One front ``f = (V, sep, F)``.

    Attributes:
        index: Position in elimination order (children before parents).
        eliminated: Block ids of ``V``, in the front's coordinate order.
        separator: Block ids of ``sep``, in coordinate order after ``V``.
        sources: Source ids of ``F`` (original sources and children's messages).
        message: Source id of the message ``M_f`` (``-1`` when ``sep`` is empty).
        parent: The front that consumes ``M_f`` (``-1``: a root front).
        level: 1 for a front without children, else 1 + the largest child level.
        cls: Index of the front's class.
        n_e, n_s: Widths of ``V`` and ``sep``.
        n_own: Width of the coordinates ``M_f`` is delivered in: its recipe when the parent
            assembles it, after the substitutions in between (0 for a root front).
    """

    index: int
    eliminated: tuple[int, ...]
    separator: tuple[int, ...]
    sources: tuple[int, ...]
    message: int
    parent: int
    level: int
    cls: int
    n_e: int
    n_s: int
    n_own: int

    @property
    def width(self) -> int:
        return self.n_e + self.n_s

    @property
    def nnz_L(self) -> int:
        """Entries of this front's columns of ``L`` (dense lower triangle of D plus Z)."""
        return self.n_e * (self.n_e + 1) // 2 + self.n_e * self.n_s


@dataclass(frozen=True)
class FrontClass:
    """Fronts sharing ``(n_e; n_s; n_own)``; one operator is compiled per class."""

    index: int
    n_e: int
    n_s: int
    n_own: int
    fronts: tuple[int, ...]

    @property
    def label(self) -> str:
        return f"({self.n_e}; {self.n_s}; {self.n_own})"


class Recovery(NamedTuple):
    """Recovery of one substituted twist: ``x = X x_parent + S u`` (eq. 6).

    Attributes:
        twist: The twist block recovered.
        parent: Parent twist block (``-1``: the world, ``x_world = 0``).
        tangent: The joint's tangent block (``-1`` for a fixed joint).
        body: ``(twist set key, body index)``, naming the factors ``X_b``, ``S_b``.
        front: The front after whose downward step every input is known (``-1``: the twist is
            identically zero).
    """

    twist: int
    parent: int
    tangent: int
    body: tuple
    front: int


@dataclass(frozen=True)
class Recoveries:
    """Recovery records as parallel tables, parents before children; iterate for ``Recovery`` rows."""

    twist: tuple[int, ...]
    parent: tuple[int, ...]
    tangent: tuple[int, ...]
    front: tuple[int, ...]
    symbolic: object = field(repr=False, compare=False)

    def __len__(self) -> int:
        return len(self.twist)

    def __getitem__(self, i: int) -> Recovery:
        x = self.twist[i]
        return Recovery(x, self.parent[i], self.tangent[i], self.symbolic.twist_body[x], self.front[i])

    def __iter__(self):
        return (self[i] for i in range(len(self.twist)))


@dataclass(frozen=True)
class Layout:
    """Per-instance storage (float32 words) and offsets; see the module docstring."""

    front_offset: tuple[int, ...]
    rhs_offset: tuple[int, ...]
    slot_offset: tuple[int, ...]
    solution_offset: tuple[int, ...]
    words: dict

    @property
    def total_words(self) -> int:
        return sum(self.words.values())

    @property
    def bytes_per_instance(self) -> int:
        return self.total_words * FLOAT_BYTES


def build_layout(sym, fronts, n_sources: int, recoveries, columns: int = 1) -> Layout:
    """Offsets of fronts, right-hand-side slabs, residual slots and solutions (see the module docstring)."""
    front_offset, rhs_offset = [], []
    fw = rw = 0
    for f in fronts:
        front_offset.append(fw)
        fw += f.n_e * f.n_e + f.n_e * f.n_s + f.n_s * f.n_s
        rhs_offset.append(rw)
        rw += (f.n_e + f.n_s) * columns
    # Sources of one term are contiguous and share a slot size.
    slot_offset, sw = [], 0
    for term, (start, end) in zip(sym.terms, sym.term_sources):
        if term.stored and end > start:
            w = sym.src_width[start]
            size = w * w + w + term.rows
            slot_offset.extend(range(sw, sw + (end - start) * size, size))
            sw += (end - start) * size
        else:
            slot_offset.extend([-1] * (end - start))
    slot_offset.extend([-1] * (n_sources - sym.n_sources))  # messages live in their front's C
    solution, xw = [-1] * sym.n_blocks, 0
    widths = sym.widths
    for f in fronts:
        for b in f.eliminated:
            solution[b] = xw
            xw += widths[b]
    for x in recoveries.twist:
        solution[x] = xw
        xw += 6
    words = {"fronts": fw, "rhs": rw, "slots": sw, "solution": xw}
    return Layout(tuple(front_offset), tuple(rhs_offset), tuple(slot_offset), tuple(solution), words)


@dataclass(frozen=True)
class Plan:
    """The elimination plan of a problem under an order (``br.plan``). Immutable.

    Attributes:
        symbolic: The problem's ``SymbolicProblem`` (block ids, widths, relations); order: the ``Order`` used.
        fronts: Fronts in elimination order; classes: ``(n_e; n_s; n_own)`` in order of first appearance.
        source_entries: Final recipe of every source (original sources, then messages) when its front
            assembled it: entries ``(slot_lo, slot_hi, block, col_lo, col_hi, chain)``.
        source_producer: For every message source, the front that produced it.
        chains: Factor chains as cons lists: ``chains[c] = (("X"|"S", twist set key, body), rest)`` means
            ``E_c = F E_rest``; chain 0 is the identity.
        recoveries: Recovery records of the substituted twists, parents first.
        rides: Per block that sat in a separator, the fronts it rode before elimination (the plan's *widening*).
        layout: Per-instance storage layout.
    """

    symbolic: object
    order: object
    fronts: tuple[Front, ...]
    classes: tuple[FrontClass, ...]
    source_entries: tuple
    source_producer: dict
    chains: tuple
    recoveries: Recoveries
    rides: dict
    layout: Layout
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def instances(self) -> int:
        return self.symbolic.instances

    @property
    def problem(self):
        """The ``br.Problem`` this plan was made from while it is alive (held weakly: the plan is
        symbolic and keeps no arrays alive), else ``None``. ``br.compile`` binds it by default."""
        ref = self._cache.get("problem")
        return None if ref is None else ref()

    @property
    def levels(self) -> tuple[tuple[int, ...], ...]:
        """Front ids per level (level 1 first); fronts of one level are independent."""
        if "levels" not in self._cache:
            out = [[] for _ in range(self.depth)]
            for f in self.fronts:
                out[f.level - 1].append(f.index)
            self._cache["levels"] = tuple(tuple(x) for x in out)
        return self._cache["levels"]

    @property
    def depth(self) -> int:
        return max((f.level for f in self.fronts), default=0)

    @property
    def max_separator(self) -> int:
        return max((f.n_s for f in self.fronts), default=0)

    @property
    def nnz_L(self) -> int:
        return sum(f.nnz_L for f in self.fronts)

    def children(self, f: int) -> tuple[int, ...]:
        if "children" not in self._cache:
            ch = [[] for _ in self.fronts]
            for g in self.fronts:
                if g.parent >= 0:
                    ch[g.parent].append(g.index)
            self._cache["children"] = tuple(tuple(c) for c in ch)
        return self._cache["children"][f]

    def chain_factors(self, chain: int) -> tuple:
        """Factors of a chain, first applied first: ``E = F_1 F_2 ... F_k``."""
        out = []
        while chain > 0:
            factor, chain = self.chains[chain]
            out.append(factor)
        return tuple(out)

    def report(self):
        """The plan's ``PlanReport`` (Table II of the paper)."""
        if "report" not in self._cache:
            with no_gc():
                self._cache["report"] = PlanReport.of(self)
        return self._cache["report"]

    def __repr__(self):
        return f"<Plan {self.order.describe()}: {len(self.fronts)} fronts, {len(self.classes)} classes, depth {self.depth}>"
