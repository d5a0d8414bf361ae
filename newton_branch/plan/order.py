"""Elimination orders: action lists built by four recipes, concatenated with ``+`` and ``sum``. Pure Python.

An order is a sequence of *actions* on the planner's state (paper Sec. III-B): ``("substitute", x_b)``
applies SUBSTITUTE to a twist block, ``("eliminate", V)`` ELIMINATE to a tuple of unknown blocks.

* ``tree(u)``: per frame, bodies in postorder: SUBSTITUTE(x_b), then ELIMINATE({u_b}) (articulated bodies).
* ``dense(u)``: SUBSTITUTE every x, then per frame ELIMINATE all u of the frame as one supernode.
* ``frames(sel, time="chrono"|"cyclic")``: SUBSTITUTE every x of ``sel``, then ELIMINATE the frames ``U_t``
  chronologically or by cyclic reduction (odd frames level by level).
* ``eliminate(o)``: ELIMINATE free blocks (one front per block, or one for all with ``together=True``).

Recipes are resolved against a problem's ``SymbolicProblem`` when planned.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..problem.blocksets import BlockSlice, as_slice, symbolic_slice

TIMES = ("chrono", "cyclic")  # the time axis of the frames order: frame by frame, or cyclic reduction

SUBSTITUTE = "substitute"
ELIMINATE = "eliminate"


class Order:
    """A concatenation of recipes; ``a + b`` and ``sum([a, b, ...])`` concatenate."""

    def __init__(self, recipes=()):
        self.recipes: tuple[_Recipe, ...] = tuple(recipes)

    def __add__(self, other) -> Order:
        if not isinstance(other, Order):
            return NotImplemented
        return Order(self.recipes + other.recipes)

    def __radd__(self, other) -> Order:
        if isinstance(other, int) and other == 0:  # sum([...]) starts at 0
            return self
        return NotImplemented

    def describe(self) -> str:
        return " + ".join(r.describe() for r in self.recipes) or "(empty)"

    def symbolic(self) -> Order:
        """The same recipes over ``SetInfo`` slices (structure only, no arrays): what a plan keeps."""
        return Order([_Recipe(r.name, tuple(symbolic_slice(s) for s in r.slices), r.option) for r in self.recipes])

    def actions(self, sym) -> list:
        """``[(recipe_index, op, payload)]`` for every action, resolved against ``sym``."""
        out = []
        for i, recipe in enumerate(self.recipes):
            out.extend([(i, op, payload) for op, payload in recipe.actions(sym)])
        return out

    def __repr__(self):
        return f"<Order {self.describe()}>"


@dataclass(frozen=True, eq=False)
class _Recipe:
    name: str
    slices: tuple[BlockSlice, ...]
    option: str = ""

    def describe(self) -> str:
        args = ", ".join(s.describe() for s in self.slices)
        return f"{self.name}({args}{', ' + self.option if self.option else ''})"

    # -- helpers --------------------------------------------------------------------------------
    def _range(self, sym, sl: BlockSlice):
        r = sym.ranges.get(sl.base.key)
        if r is None:
            raise ValueError(
                f"order {self.describe()}: block set {sl.base.name!r} is not in this problem (no term binds it); "
                f"add a term on it or drop it from the order"
            )
        return r

    def _substitutions(self, sym, sl: BlockSlice) -> list:
        """SUBSTITUTE actions for the twists of a tangent slice, per frame, leaves first."""
        x = sym.ranges[sl.base.key].set.twists_key if sl.base.kind == "tangent" else None
        if x is None or x not in sym.ranges:
            return []
        r = sym.ranges[x]
        selected = set(sl.elements)
        post = [b for b in sl.base.robot.postorder if b in selected]
        return [(SUBSTITUTE, r.base + t * r.n_elements + b) for t in sl.frames for b in post]

    def actions(self, sym) -> list:
        """``[(op, payload)]`` of this recipe."""
        for sl in self.slices:
            self._range(sym, sl)
        return getattr(self, "_actions_" + self.name)(sym)

    def _actions_tree(self, sym) -> list:
        (sl,) = self.slices
        u = sl.base
        ur = sym.ranges[u.key]
        xr = sym.ranges.get(ur.set.twists_key)
        width = u.robot.dof_width
        selected = set(sl.elements)
        post = [b for b in u.robot.postorder if b in selected]
        out = []
        for t in sl.frames:
            ub = ur.base + t * ur.n_elements
            xb = xr.base + t * xr.n_elements if xr is not None else -1
            for b in post:
                if xr is not None:
                    out.append((SUBSTITUTE, xb + b))
                if width[b]:
                    out.append((ELIMINATE, (ub + b,)))
        return out

    def _actions_dense(self, sym) -> list:
        (sl,) = self.slices
        u = sl.base
        out = self._substitutions(sym, sl)
        ur = sym.ranges[u.key]
        bodies = sorted((b for b in sl.elements if u.robot.dof_width[b]), key=lambda b: u.robot.dof_start[b])
        if bodies:
            out += [(ELIMINATE, tuple(ur.base + t * ur.n_elements + b for b in bodies)) for t in sl.frames]
        return out

    def _frame_blocks(self, sym, t) -> tuple:
        out = []
        for sl in self.slices:
            if t not in sl.frame_set:
                continue
            s = sl.base
            els = sl.elements
            if s.kind == "tangent":
                els = sorted((b for b in els if s.robot.dof_width[b]), key=lambda b: s.robot.dof_start[b])
            r = sym.ranges[s.key]
            base = r.base + t * r.n_elements
            out.extend(base + e for e in els)
        return tuple(out)

    def _actions_frames(self, sym) -> list:
        out = []
        for sl in self.slices:
            out += self._substitutions(sym, sl)
        frames, seen = [], set()
        for sl in self.slices:
            frames += [t for t in sl.frames if t not in seen]
            seen.update(sl.frames)
        order = []
        if self.option == "time='cyclic'":
            while len(frames) > 1:
                order += frames[1::2]
                frames = frames[0::2]
        order += frames
        for t in order:
            blocks = self._frame_blocks(sym, t)
            if blocks:
                out.append((ELIMINATE, blocks))
        return out

    def _actions_eliminate(self, sym) -> list:
        (sl,) = self.slices
        blocks = [blk for row in sym.block_ids(sl) for blk in row if sym.widths[blk]]
        if self.option == "together":
            return [(ELIMINATE, tuple(blocks))] if blocks else []
        return [(ELIMINATE, (blk,)) for blk in blocks]


def _tangent_slice(u, recipe: str) -> BlockSlice:
    sl = as_slice(u)
    if sl.kind != "tangent":
        hint = " (pass the tangent set u itself, not u.dofs)" if sl.kind == "dof" else ""
        raise ValueError(f"br.order.{recipe}: expects joint tangents from br.tangents, got {sl.describe()} ({sl.kind} blocks){hint}")
    return sl


def tree(u) -> Order:
    """Tree order over joint tangents ``u`` (a set or a slice): per frame, postorder, SUBSTITUTE(x_b) then ELIMINATE({u_b})."""
    return Order([_Recipe("tree", (_tangent_slice(u, "tree"),))])


def dense(u) -> Order:
    """Dense order: SUBSTITUTE every twist of ``u``, then ELIMINATE each frame's tangents as one front."""
    return Order([_Recipe("dense", (_tangent_slice(u, "dense"),))])


def frames(sel, time: str = "chrono") -> Order:
    """Frame order: SUBSTITUTE every twist of ``sel``, then ELIMINATE ``U_t`` per frame.

    Args:
        sel: Tangents or free blocks with a frame axis (a set, a slice, or a list of them); ``U_t``
            is every selected block at frame ``t``.
        time: ``"chrono"`` (frames in order: fronts ``[U_t; U_t+1]``, depth T) or ``"cyclic"``
            (cyclic reduction: odd frames level by level, fronts ``[U_t; U_t-1, U_t+1]``, depth
            ``ceil(log2 T) + 1``).
    """
    if time not in TIMES:
        raise ValueError(f"br.order.frames: time={time!r} is not supported; use 'chrono' or 'cyclic'")
    sels = sel if isinstance(sel, (list, tuple)) else [sel]
    slices = []
    for s in sels:
        sl = as_slice(s)
        if sl.kind not in ("tangent", "free"):
            raise ValueError(f"br.order.frames: selects tangents or free blocks, got {sl.describe()} ({sl.kind} blocks)")
        if sl.base.frames is None:
            raise ValueError(f"br.order.frames: {sl.describe()} has no frame axis; declare frames=T (or use br.order.dense / br.order.eliminate)")
        slices.append(sl)
    if not slices:
        raise ValueError("br.order.frames: nothing selected")
    return Order([_Recipe("frames", tuple(slices), f"time={time!r}")])


def eliminate(o, together: bool = False) -> Order:
    """ELIMINATE blocks ``o`` (free blocks, or tangents outside a tree): one front per block, or one for all."""
    sl = as_slice(o)
    if sl.kind == "twist":
        raise ValueError(f"br.order.eliminate: {sl.describe()} are twists, which are substituted, not eliminated")
    if sl.kind == "dof":
        raise ValueError("br.order.eliminate: eliminate whole blocks (u or u[bodies]), not single dofs")
    return Order([_Recipe("eliminate", (sl,), "together" if together else "")])


__all__ = ["Order", "tree", "dense", "frames", "eliminate", "SUBSTITUTE", "ELIMINATE"]
