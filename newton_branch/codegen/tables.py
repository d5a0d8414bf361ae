"""Lowering a plan to the host-built tables of the THREAD front kernels, and the solver workspace layout.

Nothing here re-decides the plan: every offset comes from the plan's fronts, recipes, recoveries and
layout. The workspace of one instance is one float32 row:

``[ fronts D|G|C | right-hand sides | residual slots | coefficient slots | solutions ]``

Residual slots are the plan's (``J~^T J~ | J~^T r~ | r~``); *coefficient slots* hold the by-reference
coefficients of damping (a diagonal of ``w`` words) and quadratic terms (``w x w``), gathered from the
caller's arrays at every ``factor()``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fronts import FACTOR_S, FACTOR_X, SOURCE_DIAGONAL, SOURCE_MATRIX, SOURCE_MESSAGE, SOURCE_SLOT


@dataclass(frozen=True)
class Workspace:
    """Word offsets of the regions of one instance's workspace row.

    Attributes:
        rhs: First word of the right-hand-side slabs.
        slots: First word of the residual slots.
        coefficients: First word of the coefficient slots.
        solution: First word of the solutions (unknowns, then recovered twists).
        words: Total words per instance.
        coefficient_offset: Source id -> first word of its coefficient slot.
    """

    rhs: int
    slots: int
    coefficients: int
    solution: int
    words: int
    coefficient_offset: dict


def workspace_layout(plan) -> Workspace:
    words = plan.layout.words
    rhs = words["fronts"]
    slots = rhs + words["rhs"]
    coef = slots + words["slots"]
    sym = plan.symbolic
    offsets, w_coef = {}, 0
    for term, (start, end) in zip(sym.terms, sym.term_sources):
        if term.stored:
            continue
        for s in range(start, end):
            w = sym.src_width[s]
            offsets[s] = coef + w_coef
            w_coef += w if term.kind == "damping" else w * w
    solution = coef + w_coef
    return Workspace(rhs, slots, coef, solution, solution + words["solution"], offsets)


def build_tables(plan, ws: Workspace, resolve: bool = True) -> tuple[dict, dict]:
    """Numpy int32 arrays of every ``FrontTables`` field (see ``codegen.fronts``), and the table index
    of every plan source (its row in the ``src_*`` tables).

    ``resolve=False`` (a dofs-only solver, ``br.compile(..., resolve=False)``): the recovery lists
    ``rec_*`` are empty, so no kernel variant (table-driven or specialised from these tables)
    recovers a substituted twist (eq. 6) in its downward sweep; the plan must have no twist as a
    front column (``Solver`` checks)."""
    sym = plan.symbolic
    layout = plan.layout
    widths = sym.widths
    twist_sets = [r.set for r in sym.ranges.values() if r.set.kind == "twist"]
    if len(twist_sets) > 1:
        raise NotImplementedError(
            f"the THREAD kernels support one twist set per problem; this problem has {', '.join(x.name for x in twist_sets)}"
        )
    robot = twist_sets[0].robot if twist_sets else None
    frame_of = [0] * sym.n_blocks
    for r in sym.ranges.values():
        for t in range(r.n_frames):
            lo = r.base + t * r.n_elements
            frame_of[lo : lo + r.n_elements] = [t] * r.n_elements
    chain_ids = {}
    chain_start, factor_kind, factor_body, factor_dof, factor_d = [0], [], [], [], []

    def chain_index(c: int) -> int:
        if c == 0:
            return -1
        if c not in chain_ids:
            for kind, _, body in plan.chain_factors(c):
                factor_kind.append(FACTOR_X if kind == "X" else FACTOR_S)
                factor_body.append(body)
                factor_dof.append(robot.dof_start[body])
                factor_d.append(robot.dof_width[body])
            chain_ids[c] = len(chain_start) - 1
            chain_start.append(len(factor_kind))
        return chain_ids[c]

    sol = [ws.solution + o if o >= 0 else -1 for o in layout.solution_offset]
    zero = {r.twist for r in plan.recoveries if r.front < 0}  # twists fixed to the world: read as 0
    T = {k: [] for k in ("front_d", "front_ne", "front_ns", "front_rhs", "front_src", "front_sol", "front_sep", "front_rec",
                         "src_kind", "src_w", "src_h", "src_g", "src_entry", "entry_lo", "entry_hi", "entry_col", "entry_k",
                         "entry_chain", "entry_frame", "sep_off", "rec_twist", "rec_parent", "rec_tangent", "rec_body",
                         "rec_frame", "rec_dof", "rec_d")}
    recs = {}
    for r in plan.recoveries if resolve else ():
        recs.setdefault(r.front, []).append(r)
    last = len(plan.fronts) - 1
    recs.setdefault(last, [])
    recs[last] = [r for r in recs.get(-1, [])] + recs[last]  # zero twists: written by the first front down
    producer = plan.source_producer
    source_index = {}
    for f in plan.fronts:
        T["front_d"].append(layout.front_offset[f.index])
        T["front_ne"].append(f.n_e)
        T["front_ns"].append(f.n_s)
        T["front_rhs"].append(ws.rhs + layout.rhs_offset[f.index])
        T["front_src"].append(len(T["src_kind"]))
        T["front_sol"].append(sol[f.eliminated[0]])
        T["front_sep"].append(len(T["sep_off"]))
        T["front_rec"].append(len(T["rec_twist"]))
        cols, n = {}, 0
        for b in f.eliminated + f.separator:
            cols[b] = n
            n += widths[b]
        for b in f.separator:
            T["sep_off"].extend(range(sol[b], sol[b] + widths[b]) if b not in zero else [-1] * widths[b])
        for s in f.sources:
            source_index[s] = len(T["src_kind"])
            T["src_entry"].append(len(T["entry_lo"]))
            if s in producer:
                child = plan.fronts[producer[s]]
                T["src_kind"].append(SOURCE_MESSAGE)
                T["src_w"].append(child.n_s)
                T["src_h"].append(layout.front_offset[child.index] + child.n_e * child.n_e + child.n_e * child.n_s)
                T["src_g"].append(ws.rhs + layout.rhs_offset[child.index] + child.n_e)
            else:
                term = sym.terms[sym.src_term[s]]
                w = sym.src_width[s]
                T["src_w"].append(w)
                if term.stored:
                    o = ws.slots + layout.slot_offset[s]
                    T["src_kind"].append(SOURCE_SLOT)
                    T["src_h"].append(o)
                    T["src_g"].append(o + w * w)
                else:
                    T["src_kind"].append(SOURCE_DIAGONAL if term.kind == "damping" else SOURCE_MATRIX)
                    T["src_h"].append(ws.coefficient_offset[s])
                    T["src_g"].append(-1)
            for lo, hi, blk, c0, c1, ch in plan.source_entries[s]:
                T["entry_lo"].append(lo)
                T["entry_hi"].append(hi)
                T["entry_col"].append(cols[blk] + c0)
                T["entry_k"].append(c1 - c0)
                T["entry_chain"].append(chain_index(ch))
                T["entry_frame"].append(frame_of[blk])
        for r in recs.get(f.index, []):
            key, body = r.body
            T["rec_twist"].append(sol[r.twist])
            T["rec_parent"].append(sol[r.parent] if r.parent >= 0 and r.parent not in zero else -1)
            T["rec_tangent"].append(sol[r.tangent] if r.tangent >= 0 else -1)
            T["rec_body"].append(body)
            T["rec_frame"].append(frame_of[r.twist])
            T["rec_dof"].append(robot.dof_start[body])
            T["rec_d"].append(robot.dof_width[body])
    for key, total in (("front_src", "src_kind"), ("front_sep", "sep_off"), ("front_rec", "rec_twist"), ("src_entry", "entry_lo")):
        T[key].append(len(T[total]))
    T["chain_start"] = chain_start
    T["factor_kind"], T["factor_body"], T["factor_dof"], T["factor_d"] = factor_kind, factor_body, factor_dof, factor_d
    out = {k: np.asarray(v if v else [0], dtype=np.int32) for k, v in T.items()}
    out["has_x"] = int(bool(twist_sets) and twist_sets[0].has_frame_change)
    return out, source_index
