"""The symbolic planner (paper Sec. III-B): SUBSTITUTE and ELIMINATE over live blocks and sources.

State: the *live* blocks and a set of *sources*, each a quadratic in a slot with a *recipe* of
entries. An entry ``(slot_lo, slot_hi, block, col_lo, col_hi, chain)`` maps slot coordinates onto
coordinates of a block through ``E = F_1 F_2 ... F_k``, the factor *chain* (``X_b`` / ``S_b``
factors; chain 0 is the identity), so the source contributes ``E^T H_s E`` and ``E^T g_s``.

* SUBSTITUTE(x_b): every entry on ``x_b`` becomes one on ``x_pa(b)`` (chain ``. X_b``, unless the
  parent is the world; ``X_b`` is omitted when the twists have no frame change) and one on ``u_b``
  (chain ``. S_b``, unless ``d_b = 0``); ``x_b`` leaves the live set and a recovery record is kept.
* ELIMINATE(V): ``F`` = the sources touching ``V``, ``sep`` = the other blocks they touch; emit the
  front ``(V, sep, F)``, drop ``F``, and if ``sep`` is not empty add the message ``M_f``, a source on
  ``sep`` with an identity recipe.

SUBSTITUTE is applied lazily: it re-indexes the sources touching ``x_b`` onto ``x_pa(b)`` and
``u_b`` and records the rule; an entry on a substituted twist is rewritten when its source is
assembled, through the memoized *expansion* of the twist over the live blocks at that moment. The
recipes are those of applying each rule eagerly, at the cost of one rewrite per source.

Pure Python: no Warp, no arrays.
"""

from __future__ import annotations

import contextlib
import gc

from .order import ELIMINATE, SUBSTITUTE, Order
from .plan_types import Front, FrontClass, Plan, Recoveries, build_layout
from .units import format_bytes, parse_bytes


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
    with _no_gc():
        sym = problem.symbolic() if hasattr(problem, "symbolic") else problem
        if sym.n_sources == 0:
            raise ValueError("br.plan: the problem has no terms; add residual, quadratic or damping terms first")
        actions = list(order.actions(sym))
        position = _check_actions(sym, order, actions)
        p = _Planner(sym, order, position).run(actions)
    if budget is not None:
        need = p.layout.bytes_per_instance * sym.instances
        if need > budget:
            raise ValueError(
                f"br.plan: the {order.describe()} plan needs {format_bytes(p.layout.bytes_per_instance)} per instance x "
                f"{sym.instances} instances = {format_bytes(need)} of storage, over the memory_budget of "
                f"{format_bytes(budget)}; choose another order, fewer instances, or a larger budget"
            )
    return p


@contextlib.contextmanager
def _no_gc():
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def _check_actions(sym, order: Order, actions) -> dict:
    """Reject an order that eliminates or substitutes a block twice or leaves blocks behind.

    Returns the action position of every block (where it leaves the live set)."""
    done = {}
    kinds, widths = sym.kinds, sym.widths
    for i, (ri, op, payload) in enumerate(actions):
        for blk in (payload,) if op == SUBSTITUTE else payload:
            if blk in done or (op == ELIMINATE and kinds[blk] == "twist"):
                _action_error(sym, order, actions, ri, op, blk, done)
            done[blk] = i
    if len(done) != sym.n_blocks:
        missing = [blk for blk in range(sym.n_blocks) if blk not in done and (widths[blk] or kinds[blk] == "twist")]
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


class _Planner:
    """Planner state (see the module docstring).

    ``block_srcs[b]`` lists, with repeats, the sources that touch block ``b`` directly or through
    substituted twists (dead ones are skipped when read). Sources with a single entry on an unknown
    block never change before that block is eliminated and are kept apart in ``unary``."""

    def __init__(self, sym, order: Order, position: dict):
        self.sym = sym
        self.order = order
        self.position = position
        self.widths = sym.widths
        self.entries = list(sym.src_entries)  # None once assembled into a front
        self.final_entries = list(sym.src_entries)
        kinds = sym.kinds
        block_srcs = [[] for _ in range(sym.n_blocks)]
        unary = [[] for _ in range(sym.n_blocks)]
        twisty = set()  # sources with an entry on a twist: rewritten when assembled
        for s, es in enumerate(self.entries):
            if len(es) == 1:
                blk = es[0][2]
                if kinds[blk] != "twist":
                    unary[blk].append(s)
                else:
                    block_srcs[blk].append(s)
                    twisty.add(s)
            else:
                for e in es:
                    block_srcs[e[2]].append(s)
                    if kinds[e[2]] == "twist":
                        twisty.add(s)
        self.block_srcs, self.unary, self.twisty = block_srcs, unary, twisty
        self.live = bytearray([1]) * sym.n_blocks
        self.chains = [(None, 0)]  # chain id -> (first factor, rest of the chain); 0: identity
        self._chain_memo = {}  # (factor, rest) -> chain id
        self.has_x = {key: r.set.has_frame_change for key, r in sym.ranges.items() if r.set.kind == "twist"}
        self.version = 0  # SUBSTITUTE count: expansions computed at an older count are stale
        self._expansion = {}  # twist -> (version, [(block, width, chain), ...])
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
        """``[(block, width, chain)]``: the substituted twist ``x`` over the live blocks, now."""
        memo = self._expansion.get(x)
        if memo is not None and memo[0] == self.version:
            return memo[1]
        sym = self.sym
        p, ub = sym.twist_parent[x], sym.twist_tangent[x]
        set_key, body = sym.twist_body[x]
        out = []
        if p >= 0:
            fx = ("X", set_key, body) if self.has_x[set_key] else None
            if self.live[p]:
                out.append((p, 6, self._cons(fx, 0) if fx else 0))
            else:
                for blk, w, ch in self.expansion(p):
                    out.append((blk, w, self._cons(fx, ch) if fx else ch))
        if ub >= 0:
            out.append((ub, self.widths[ub], self._cons(("S", set_key, body), 0)))
        self._expansion[x] = (self.version, out)
        return out

    def _resolve(self, es: tuple) -> tuple:
        """A source's entries with every substituted twist expanded (``es`` itself if none is)."""
        live = self.live
        out = []
        for e in es:
            blk = e[2]
            if live[blk] or self.sym.kinds[blk] != "twist":
                out.append(e)
            else:
                lo, hi = e[0], e[1]
                for tb, w, ch in self.expansion(blk):
                    out.append((lo, hi, tb, 0, w, ch))
        return tuple(out)

    def eliminate(self, V: tuple):
        entries, block_srcs, widths = self.entries, self.block_srcs, self.widths
        fi = len(self.fronts)
        dynamic = set()
        F = []
        for v in V:
            dynamic.update(block_srcs[v])
            F.extend(self.unary[v])
        sep = set()
        final, producer, consumer = self.final_entries, self.src_producer, self.src_consumer
        resolve, twisty = self._resolve, self.twisty
        for s in dynamic:
            es = entries[s]
            if es is None:
                continue
            F.append(s)
            if s in twisty:
                es = final[s] = resolve(es)
            for e in es:
                sep.add(e[2])
            if s in producer:
                consumer[s] = fi
            entries[s] = None
        F.sort()
        sep.difference_update(V)
        pos = self.position
        sep = tuple(sorted(sep, key=lambda b: (pos[b], b)))
        message = -1
        if sep:
            message = len(entries)
            lo, es = 0, []
            kinds = self.sym.kinds
            for b in sep:
                w = widths[b]
                es.append((lo, lo + w, b, 0, w, 0))
                lo += w
                block_srcs[b].append(message)
                if kinds[b] == "twist":
                    self.twisty.add(message)
            es = tuple(es)
            entries.append(es)
            final.append(es)
            producer[message] = fi
        for v in V:
            self.live[v] = 0
            self.front_of[v] = fi
            block_srcs[v] = None
        self.fronts.append((tuple(V), sep, tuple(F), message))

    def finish(self) -> Plan:
        sym, widths = self.sym, self.widths
        for s, es in enumerate(self.entries):
            if es is not None and s in self.twisty:  # never assembled: substituted into the world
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
        rides = {}
        for fi, (V, sep, F, m) in enumerate(self.fronts):
            n_e = sum(widths[b] for b in V)
            n_s = sum(widths[b] for b in sep)
            key = (n_e, n_s, n_own[fi])
            ci = classes.setdefault(key, len(classes))
            class_of.append(ci)
            for b in sep:
                rides[b] = rides.get(b, 0) + 1
            fronts.append(Front(fi, V, sep, F, m, parent[fi], level[fi], ci, n_e, n_s, n_own[fi]))
        members = [[] for _ in classes]
        for fi, ci in enumerate(class_of):
            members[ci].append(fi)
        front_classes = tuple(FrontClass(ci, k[0], k[1], k[2], tuple(members[ci])) for k, ci in classes.items())
        recoveries = self._recoveries()
        return Plan(
            symbolic=sym,
            order=self.order,
            fronts=tuple(fronts),
            classes=front_classes,
            source_entries=tuple(self.final_entries),
            source_producer=dict(self.src_producer),
            chains=tuple(self.chains),
            recoveries=recoveries,
            rides=rides,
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
