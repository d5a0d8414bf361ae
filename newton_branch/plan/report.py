"""Plan reports (paper Table II): fronts, classes, depth, separators, fill, storage, flops, widening.

Flop model (per instance, one factor and one solve, 1 multiply-add = 2 flops):
  * factor of a front: ``chol(D)`` ``n_e^3/3``, ``Z = L^-1 G`` ``n_e^2 n_s``, ``M_f = C - Z^T Z``
    ``n_e n_s (n_s + 1)``;
  * solve: upward ``y = L^-1 h``, ``m = c - Z^T y`` and downward ``e = -L^-T (y + Z s)``:
    ``2 n_e^2 + 4 n_e n_s``; twist recovery ``2*6*d_b`` (+ ``2*36`` with a frame change);
  * assembly (eq. 3): for every source, ``H_s E`` through each entry's chain (``2 w r c`` per
    ``r x c`` factor) and ``E_i^T (H_s E)_j`` (``2 k_i w_i k_j``) per entry pair.
Pure Python.
"""

from __future__ import annotations

import bisect
import heapq
from collections import Counter
from dataclasses import dataclass
from operator import itemgetter

from ..units import FLOAT_BYTES, format_bytes

_lo_chain = itemgetter(0, 5)


def _factor_flops(n_e: int, n_s: int) -> int:
    return n_e**3 // 3 + n_e * n_e * n_s + n_e * n_s * (n_s + 1)


def _solve_flops(n_e: int, n_s: int) -> int:
    return 2 * n_e * n_e + 4 * n_e * n_s


def _factor_shape(sym, factor) -> tuple[int, int]:
    kind, key, body = factor
    if kind == "X":
        return 6, 6
    return 6, sym.ranges[key].set.robot.dof_width[body]


def _assembly_flops(plan) -> int:
    sym = plan.symbolic
    unit = {0: 0}

    def chain_unit(c: int) -> int:
        if c not in unit:
            factor, rest = plan.chains[c]
            r, k = _factor_shape(sym, factor)
            unit[c] = chain_unit(rest) + 2 * r * k
        return unit[c]

    def source_flops(w, es) -> int:
        # H_s E through every chain, E^T g, and E_i^T (H_s E)_j over all entry pairs
        units = kw = k = 0
        for lo, hi, _, c0, c1, ch in es:
            units += unit[ch] if ch in unit else chain_unit(ch)
            kw += (c1 - c0) * (hi - lo)
            k += c1 - c0
        return w * units + 2 * kw + 2 * kw * k

    total = 0
    final = plan.source_entries
    for term, (start, end) in zip(sym.terms, sym.term_sources):
        if end == start:
            continue
        widths = sym.src_width[start:end]
        if not any(sl.kind == "twist" for sl in term.samples):
            # recipes never rewritten: one cost per slot width
            for w, count in Counter(widths).items():
                k = start + widths.index(w)
                total += count * source_flops(w, final[k])
            continue
        # Sources of one term whose recipes carry the same chains at the same slot offsets cost the same.
        same_cost = {}
        for s in range(start, end):
            es = final[s]
            key = tuple(map(_lo_chain, es))
            cost = same_cost.get(key)
            if cost is None:
                cost = same_cost[key] = source_flops(widths[s - start], es)
            total += cost
    for m, f in plan.source_producer.items():  # messages: slot width n_s of the producing front
        total += source_flops(plan.fronts[f].n_s, final[m])
    return total


def _recovery_flops(plan) -> int:
    sym = plan.symbolic
    rec = plan.recoveries
    widths = sym.widths
    total = sum(2 * 6 * widths[u] for u in rec.tangent if u >= 0)
    framed = {key for key, r in sym.ranges.items() if r.set.kind == "twist" and r.set.has_frame_change}
    if framed:
        total += sum(2 * 36 for x, p in zip(rec.twist, rec.parent) if p >= 0 and sym.twist_body[x][0] in framed)
    return total


@dataclass(frozen=True)
class PlanReport:
    """What a plan costs, before any kernel exists. ``print(report)`` or ``report.as_dict()``.

    Attributes:
        order: The order's description, e.g. ``"tree(u[0..29])"``; instances: ``B``.
        fronts: Number of fronts; classes: ``[(n_e, n_s, n_own, count), ...]`` in order of first appearance.
        depth: Levels of the front tree; max_separator: widest separator ``n_s``.
        nnz_L: Entries of the factor ``L`` (per instance).
        storage_bytes: Storage per instance (float32); ``storage`` breaks it down.
        flops: Flops per instance of one assembly + factor + solve; ``flops_by_phase`` breaks it down.
        floats: Float32 words per instance (``storage_bytes / 4``).
        widening: Blocks that rode separators: total rides, and the blocks that rode the most.
        warnings: Things that will fail at run time (e.g. fronts with no source: singular).
    """

    order: str
    instances: int
    n_unknowns: int
    fronts: int
    classes: tuple
    depth: int
    max_separator: int
    nnz_L: int
    storage_bytes: int
    storage: dict
    flops: int
    flops_by_phase: dict
    floats: int
    widening: dict
    warnings: tuple

    @classmethod
    def of(cls, plan) -> PlanReport:
        """The report of a ``Plan`` (``plan.report()`` caches it)."""
        sym = plan.symbolic
        counts = {}
        for f in plan.fronts:
            counts[f.cls] = counts.get(f.cls, 0) + 1
        classes = tuple((c.n_e, c.n_s, c.n_own, counts[c.index]) for c in plan.classes)
        factor = sum(_factor_flops(f.n_e, f.n_s) for f in plan.fronts)
        solve = sum(_solve_flops(f.n_e, f.n_s) for f in plan.fronts) + _recovery_flops(plan)
        assembly = _assembly_flops(plan)
        widest = heapq.nsmallest(5, plan.rides.items(), key=lambda kv: (-kv[1], kv[0]))
        blocks = sorted(plan.rides)
        by_set = {}
        for r in sorted(sym.ranges.values(), key=lambda r: r.base):
            lo = bisect.bisect_left(blocks, r.base)
            hi = bisect.bisect_left(blocks, r.base + r.n_elements * r.n_frames)
            if hi > lo:
                by_set[r.set.name] = by_set.get(r.set.name, 0) + sum(map(plan.rides.__getitem__, blocks[lo:hi]))
        widening = {
            "total_rides": sum(plan.rides.values()),
            "by_set": by_set,
            "widest": [[sym.label(b), n] for b, n in widest],
        }
        empty = [f for f in plan.fronts if not f.sources]
        warnings = ()
        if empty:
            names = ", ".join(sym.label(f.eliminated[0]) for f in empty[:3])
            warnings = (f"{len(empty)} front(s) have no source, so their pivots will fail (H is singular): {names}; add damping or a term on them",)
        words = dict(plan.layout.words)
        return cls(
            order=plan.order.describe(),
            instances=sym.instances,
            n_unknowns=sum(f.n_e for f in plan.fronts),
            fronts=len(plan.fronts),
            classes=classes,
            depth=plan.depth,
            max_separator=plan.max_separator,
            nnz_L=plan.nnz_L,
            storage_bytes=plan.layout.bytes_per_instance,
            storage={k: v * FLOAT_BYTES for k, v in words.items()},
            flops=factor + solve + assembly,
            flops_by_phase={"assembly": assembly, "factor": factor, "solve": solve},
            floats=plan.layout.total_words,
            widening=widening,
            warnings=warnings,
        )

    def as_dict(self) -> dict:
        """A JSON-able dict with the keys of the attributes (``classes`` as lists ``[n_e, n_s, n_own, count]``)."""
        return {
            "order": self.order,
            "instances": self.instances,
            "unknowns": self.n_unknowns,
            "fronts": self.fronts,
            "classes": [list(c) for c in self.classes],
            "depth": self.depth,
            "max_separator": self.max_separator,
            "nnz_L": self.nnz_L,
            "storage_bytes": self.storage_bytes,
            "storage_bytes_total": self.storage_bytes * self.instances,
            "storage": dict(self.storage),
            "flops": self.flops,
            "flops_by_phase": dict(self.flops_by_phase),
            "floats": self.floats,
            "widening": {k: (dict(v) if isinstance(v, dict) else v) for k, v in self.widening.items()},
            "warnings": list(self.warnings),
        }

    def __str__(self) -> str:
        rows = [
            ("order", self.order),
            ("unknowns", f"{self.n_unknowns} per instance, {self.instances} instance(s)"),
            ("fronts", f"{self.fronts}"),
            ("classes", f"{len(self.classes)}: " + ", ".join(f"({e}; {s}; {o}) x{n}" for e, s, o, n in self.classes[:8])
             + (f", ... ({len(self.classes) - 8} more)" if len(self.classes) > 8 else "")),
            ("depth (levels)", f"{self.depth}"),
            ("max separator", f"{self.max_separator}"),
            ("nnz(L)", f"{self.nnz_L:,}"),
            ("storage", f"{format_bytes(self.storage_bytes)} per instance ("
             + ", ".join(f"{k} {format_bytes(v)}" for k, v in self.storage.items()) + ")"
             + (f", {format_bytes(self.storage_bytes * self.instances)} for all" if self.instances > 1 else "")),
            ("flops", f"{self.flops:,} per instance (" + ", ".join(f"{k} {v:,}" for k, v in self.flops_by_phase.items()) + ")"),
            ("floats", f"{self.floats:,} per instance"),
            ("widening", f"{self.widening['total_rides']} separator rides"
             + ("; most: " + ", ".join(f"{b} x{n}" for b, n in self.widening["widest"][:3]) if self.widening["widest"] else "")),
        ]
        width = max(len(k) for k, _ in rows)
        lines = ["Plan report", "-" * 11] + [f"{k.ljust(width)}  {v}" for k, v in rows]
        lines += [f"warning: {w}" for w in self.warnings]
        return "\n".join(lines)
