"""The symbolic planner (paper Sec. III-B): SUBSTITUTE and ELIMINATE over live blocks and sources. Pure Python.

State: the *live* blocks and *sources*, each a quadratic in a slot with a *recipe* of entries ``(slot_lo,
slot_hi, block, col_lo, col_hi, chain)`` mapping slot coordinates onto a block through ``E = F_1 ... F_k``
(the factor *chain* of ``X_b`` / ``S_b``; chain 0 the identity): the source adds ``E^T H_s E`` and ``E^T g_s``.

* SUBSTITUTE(x_b): each entry on ``x_b`` becomes one on ``x_pa(b)`` (chain ``. X_b``, unless the parent is the
  world or the twists have no frame change) and one on ``u_b`` (chain ``. S_b``, unless ``d_b = 0``); a
  recovery record is kept. Applied lazily: an entry on a substituted twist is rewritten when its source is
  assembled, through the memoized expansion of the twist (the recipes of the eager rule, one rewrite per source).
* ELIMINATE(V): ``F`` = the sources touching ``V``, ``sep`` the other blocks they touch; emit the front
  ``(V, sep, F)``, drop ``F`` and, if ``sep`` is not empty, add the message ``M_f`` on ``sep`` (identity recipe).
"""

from __future__ import annotations

import weakref
from collections import Counter
from itertools import accumulate, repeat
from operator import itemgetter

from ..units import format_bytes, parse_bytes
from . import symbolic
from .gc_pause import no_gc
from .order import ELIMINATE, SUBSTITUTE, Order
from .program import Front, FrontClass, Plan, Recoveries, build_layout
from .symbolic import SymbolicProblem


def plan(problem, order: Order, memory_budget=None) -> Plan:
    """Build the elimination plan (a front program) of ``problem`` under ``order``.

    Args:
        problem: A ``br.Problem`` (or a ``SymbolicProblem``).
        order: An ``Order`` from ``br.order`` recipes, concatenated with ``+`` / ``sum``.
        memory_budget: Optional bound on the plan's storage for all instances: bytes (int) or a
            string such as ``"512 MiB"``. A plan above it is refused before any kernel exists.

    Raises:
        ValueError: For an order that names blocks outside the problem, eliminates a block twice,
            substitutes out of order, leaves unknowns un-eliminated, or a plan over the budget.
    """
    if not isinstance(order, Order):
        raise TypeError(f"br.plan: order must be built with br.order.tree/dense/frames/eliminate, got {type(order).__name__}")
    budget = None if memory_budget is None else parse_bytes(memory_budget, "br.plan: memory_budget")
    # Planning allocates many small tuples and no cycles: the cyclic collector would only rescan them.
    with no_gc():
        sym = problem if isinstance(problem, SymbolicProblem) else symbolic.of(problem)
        if sym.n_sources == 0:
            raise ValueError("br.plan: the problem has no terms; add residual, quadratic or damping terms first")
        actions = order.actions(sym)
        position = _check_actions(sym, order, actions)
        p = _Planner(sym, order, position).run(actions)
    if sym is not problem:
        p._cache["problem"] = weakref.ref(problem)  # the default for br.compile; the plan keeps no arrays alive
    if budget is not None:
        need = p.layout.bytes_per_instance * sym.instances
        if need > budget:
            raise ValueError(
                f"br.plan: the {order.describe()} plan needs {format_bytes(p.layout.bytes_per_instance)} per instance x "
                f"{sym.instances} instances = {format_bytes(need)} of storage, over the memory_budget of "
                f"{format_bytes(budget)}; choose another order, fewer instances, or a larger budget"
            )
    return p


def _check_actions(sym, order: Order, actions) -> list:
    """Reject an order that eliminates or substitutes a block twice or leaves blocks behind.

    Returns the action position of every block (where it leaves the live set; -1: never)."""
    done = [-1] * sym.n_blocks
    kinds, widths = sym.kinds, sym.widths
    count = 0
    for i, (ri, op, payload) in enumerate(actions):
        if op == SUBSTITUTE:
            if done[payload] >= 0:
                _action_error(sym, order, actions, ri, op, payload, done)
            done[payload] = i
            count += 1
            continue
        for blk in payload:
            if done[blk] >= 0 or kinds[blk] == "twist":
                _action_error(sym, order, actions, ri, op, blk, done)
            done[blk] = i
        count += len(payload)
    if count != sym.n_blocks:
        missing = [blk for blk in range(sym.n_blocks) if done[blk] < 0 and (widths[blk] or kinds[blk] == "twist")]
        if missing:
            names = ", ".join(sym.label(b) for b in missing[:4])
            more = f" and {len(missing) - 4} more" if len(missing) > 4 else ""
            what = "substitute twists" if all(kinds[b] == "twist" for b in missing) else "eliminate unknowns"
            raise ValueError(f"order {order.describe()} does not {what} {names}{more}; add recipes that cover them")
    return done


def _action_error(sym, order, actions, ri, op, blk, done):
    desc = [r.describe() for r in order.recipes]
    if op == ELIMINATE and sym.kinds[blk] == "twist":
        raise ValueError(f"order {desc[ri]}: {sym.label(blk)} is a twist; twists are substituted, not eliminated")
    first = desc[actions[done[blk]][0]]
    verb = "substitutes" if op == SUBSTITUTE else "eliminates"
    past = "substituted" if sym.kinds[blk] == "twist" else "eliminated"
    raise ValueError(
        f"order {order.describe()}: {desc[ri]} {verb} {sym.label(blk)}, which {first} already {past}; "
        f"every block is eliminated (or substituted) exactly once"
    )


_block_of = itemgetter(2)


class _Planner:
    """Planner state (see the module docstring).

    ``block_srcs[b]`` lists, with repeats, the sources that touch block ``b`` directly or through
    substituted twists (dead ones are skipped when read). Sources with a single entry on an unknown
    block never change before that block is eliminated and are kept apart in ``unary``."""

    def __init__(self, sym, order: Order, position: list):
        self.sym = sym
        self.order = order
        self.position = position
        self.widths = sym.widths
        self.entries = list(sym.src_entries)  # None once assembled into a front
        self.final_entries = list(sym.src_entries)
        self.n_orig = sym.n_sources  # ids from here on are messages
        block_srcs = [[] for _ in range(sym.n_blocks)]
        unary = [[] for _ in range(sym.n_blocks)]
        twisty = set()  # sources with an entry on a twist: rewritten when assembled
        entries = self.entries
        for term, (start, end) in zip(sym.terms, sym.term_sources):
            on_twists = any(sl.kind == "twist" for sl in term.samples)
            if len(term.samples) == 1 and not on_twists:  # one entry on an unknown block
                for s in range(start, end):
                    unary[entries[s][0][2]].append(s)
                continue
            for s in range(start, end):
                for e in entries[s]:
                    block_srcs[e[2]].append(s)
            if on_twists:
                twisty.update(range(start, end))
        self.block_srcs, self.unary, self.twisty = block_srcs, unary, twisty
        self.live = bytearray([1]) * sym.n_blocks
        self.chains = [(None, 0)]  # chain id -> (first factor, rest of the chain); 0: identity
        self._chain_memo = {}  # (factor, rest) -> chain id
        self.has_x = {key: r.set.has_frame_change for key, r in sym.ranges.items() if r.set.kind == "twist"}
        self.version = 0  # SUBSTITUTE count: expansions computed at an older count are stale
        self._expansion = {}  # twist -> (version, [(block, width, chain), ...])
        self._relative = {}  # (twist set, body, live ancestor body) -> frame-relative expansion
        self._entry_memo = {}  # (twist, slot_lo, slot_hi) -> (version, expanded entries)
        self._tangent_range = {key: sym.ranges[r.set.tangents_key] for key, r in sym.ranges.items() if r.set.kind == "twist"}
        self.src_producer = {}  # message source -> producing front
        self.src_consumer = {}  # message source -> consuming front
        self.fronts = []
        self.front_of = {}
        self.sub_order = []  # twist blocks in substitution order

    def run(self, actions) -> Plan:
        substitute, eliminate = self.substitute, self.eliminate
        for ri, op, payload in actions:
            if op == SUBSTITUTE:
                substitute(payload, ri)
            else:
                eliminate(payload)
        return self.finish()

    def _cons(self, factor, rest: int) -> int:
        key = (factor, rest)
        cid = self._chain_memo.get(key)
        if cid is None:
            cid = self._chain_memo[key] = len(self.chains)
            self.chains.append(key)
        return cid

    def substitute(self, x: int, ri: int):
        sym = self.sym
        p, ub = sym.twist_parent[x], sym.twist_tangent[x]
        live = self.live
        if (p >= 0 and not live[p]) or (ub >= 0 and not live[ub]):
            desc = self.order.recipes[ri].describe()
            if p >= 0 and not live[p]:
                raise ValueError(f"order {desc}: substitutes {sym.label(x)} after its parent {sym.label(p)}; twists are substituted leaves first")
            raise ValueError(f"order {desc}: substitutes {sym.label(x)} after {sym.label(ub)} was eliminated; substitute a twist before its joint")
        srcs = self.block_srcs[x]
        if srcs:
            if p >= 0:
                self.block_srcs[p].extend(srcs)
            if ub >= 0:
                self.block_srcs[ub].extend(srcs)
        self.block_srcs[x] = None
        live[x] = 0
        self.version += 1
        self.sub_order.append(x)

    def expansion(self, x: int) -> list:
        """``[(block, width, chain)]``: the substituted twist ``x`` over the live blocks, now.

        It depends only on the body and on its first live ancestor twist, so it is kept per
        ``(twist set, body, live ancestor)`` in frame-relative form and shared by every frame."""
        memo = self._expansion.get(x)
        if memo is not None and memo[0] == self.version:
            return memo[1]
        sym, live = self.sym, self.live
        twist_parent = sym.twist_parent
        set_key, body = sym.twist_body[x]
        anc = twist_parent[x]
        while anc >= 0 and not live[anc]:
            anc = twist_parent[anc]
        anc_body = sym.twist_body[anc][1] if anc >= 0 else -1
        rel = self._relative.get((set_key, body, anc_body))
        if rel is None:
            rel = self._relative[(set_key, body, anc_body)] = self._relative_expansion(set_key, body, anc_body)
        xr = sym.ranges[set_key]
        ur = self._tangent_range[set_key]
        t = (x - xr.base) // xr.n_elements
        xbase, ubase = xr.base + t * xr.n_elements, ur.base + t * ur.n_elements
        out = [((xbase if is_twist else ubase) + b, w, ch) for is_twist, b, w, ch in rel]
        self._expansion[x] = (self.version, out)
        return out

    def _relative_expansion(self, set_key, body: int, anc_body: int) -> list:
        """``[(is_twist, body, width, chain)]`` of ``x_body`` substituted up to the live ``x_anc_body``."""
        robot = self.sym.ranges[set_key].set.robot
        has_x = self.has_x[set_key]
        path = []  # substituted twists from x_body up to (excluding) the live ancestor
        b = body
        while b >= 0 and b != anc_body:
            path.append(b)
            b = robot.parent[b]

        def through(i: int, chain: int) -> int:  # prepend X factors of path[0..i-1]
            if has_x:
                for y in reversed(path[:i]):
                    chain = self._cons(("X", set_key, y), chain)
            return chain

        out = []
        for i, y in enumerate(path):
            if robot.dof_width[y]:
                out.append((False, y, robot.dof_width[y], through(i, self._cons(("S", set_key, y), 0))))
        if anc_body >= 0:
            out.append((True, anc_body, 6, through(len(path), 0)))
        return out

    def _resolve(self, es: tuple) -> tuple:
        """A source's entries with every substituted twist expanded over the live blocks."""
        live, kinds = self.live, self.sym.kinds
        out = []
        for e in es:
            blk = e[2]
            if live[blk] or kinds[blk] != "twist":
                out.append(e)
            else:
                out.extend(self._expanded_entries(blk, e[0], e[1]))
        return tuple(out)

    def _expanded_entries(self, x: int, lo: int, hi: int) -> list:
        key = (x, lo, hi)
        memo = self._entry_memo.get(key)
        if memo is None or memo[0] != self.version:
            memo = self._entry_memo[key] = (self.version, [(lo, hi, tb, 0, w, ch) for tb, w, ch in self.expansion(x)])
        return memo[1]

    def eliminate(self, V: tuple):
        entries, block_srcs, widths = self.entries, self.block_srcs, self.widths
        fi = len(self.fronts)
        dynamic = set()
        F = []
        for v in V:
            dynamic.update(block_srcs[v])
            F.extend(self.unary[v])
        sep = set()
        final, consumer = self.final_entries, self.src_consumer
        resolve, twisty, n_orig = self._resolve, self.twisty, self.n_orig
        for s in dynamic:
            es = entries[s]
            if es is None:
                continue
            F.append(s)
            if s in twisty:
                es = final[s] = resolve(es)
            sep.update(map(_block_of, es))
            if s >= n_orig:  # a message
                consumer[s] = fi
            entries[s] = None
        F.sort()
        sep.difference_update(V)
        sep = tuple(sorted(sorted(sep), key=self.position.__getitem__))
        message = -1
        if sep:
            message = len(entries)
            ws = list(map(widths.__getitem__, sep))
            ends = list(accumulate(ws))
            es = tuple(zip([e - w for e, w in zip(ends, ws)], ends, sep, repeat(0), ws, repeat(0)))
            kinds = self.sym.kinds
            for b in sep:
                block_srcs[b].append(message)
            if "twist" in map(kinds.__getitem__, sep):
                self.twisty.add(message)
            entries.append(es)
            final.append(es)
            self.src_producer[message] = fi
        for v in V:
            self.live[v] = 0
            self.front_of[v] = fi
            block_srcs[v] = None
        self.fronts.append((tuple(V), sep, tuple(F), message))

    def finish(self) -> Plan:
        sym, widths = self.sym, self.widths
        for s in self.twisty:
            es = self.entries[s]
            if es is not None:  # never assembled: every entry was substituted into the world
                self.final_entries[s] = self._resolve(es)
        n_fronts = len(self.fronts)
        parent = [-1] * n_fronts
        n_own = [0] * n_fronts
        for _, _, _, m in self.fronts:
            g = self.src_consumer.get(m, -1)
            if g >= 0:  # (a message on twists fixed to the world is a constant: never consumed)
                f = self.src_producer[m]
                parent[f] = g
                n_own[f] = sum(widths[b] for b in {e[2] for e in self.final_entries[m]})
        level = [1] * n_fronts
        for f in range(n_fronts):
            g = parent[f]
            if g >= 0 and level[g] < level[f] + 1:
                level[g] = level[f] + 1
        classes, class_of, fronts = {}, [], []
        rides = Counter()
        width_of = widths.__getitem__
        for fi, (V, sep, F, m) in enumerate(self.fronts):
            n_e = sum(map(width_of, V))
            n_s = sum(map(width_of, sep))
            key = (n_e, n_s, n_own[fi])
            ci = classes.setdefault(key, len(classes))
            class_of.append(ci)
            rides.update(sep)
            fronts.append(Front(fi, V, sep, F, m, parent[fi], level[fi], ci, n_e, n_s, n_own[fi]))
        members = [[] for _ in classes]
        for fi, ci in enumerate(class_of):
            members[ci].append(fi)
        front_classes = tuple(FrontClass(ci, k[0], k[1], k[2], tuple(members[ci])) for k, ci in classes.items())
        recoveries = self._recoveries()
        return Plan(
            symbolic=sym,
            order=self.order.symbolic(),
            fronts=tuple(fronts),
            classes=front_classes,
            source_entries=tuple(self.final_entries),
            source_producer=dict(self.src_producer),
            chains=tuple(self.chains),
            recoveries=recoveries,
            rides=dict(rides),
            layout=build_layout(sym, fronts, len(self.final_entries), recoveries),
        )

    def _recoveries(self) -> Recoveries:
        """Recovery records, parents first; each attached to the front after whose downward step it can run."""
        sym, front_of = self.sym, self.front_of
        twist_parent, twist_tangent = sym.twist_parent, sym.twist_tangent
        order = self.sub_order[::-1]
        attach = {}
        for x in order:
            p, ub = twist_parent[x], twist_tangent[x]
            a = front_of[ub] if ub >= 0 else -1
            if p >= 0:
                ap = attach[p]
                if ap >= 0 and (a < 0 or ap < a):
                    a = ap
            attach[x] = a
        return Recoveries(
            twist=tuple(order),
            parent=tuple(twist_parent[x] for x in order),
            tangent=tuple(twist_tangent[x] for x in order),
            front=tuple(attach[x] for x in order),
            symbolic=sym,
        )
