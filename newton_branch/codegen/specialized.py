"""Plan-specialised THREAD and LANES kernels (``br.compile(..., specialize=True)``): one module per plan.

The serial schedule's table-driven ``fused_kernel`` (``codegen.thread``) reads offsets, widths and recipes
from ``FrontTables`` at run time. Here the same tables are lowered into the text of a kernel with the fronts
in postorder as straight-line code: every offset, width, source and factor chain a literal, each front a
register matrix ``A_f`` (``n x n``, ``n = n_e + n_s``) with right-hand side ``h_f``, its message ``(M_f, m_f)``
in registers until its parent assembles it; ``L | Z`` and ``y`` are stored for the downward sweep and later solves.

Two kernels per plan: ``step_kernel`` (assemble, factor, up, down: ``step()``, ``factor()``) and
``resolve_kernel`` (right-hand sides with an injected ``A^T v`` on the stored factors: ``solve()``). The
per-class operators come from ``codegen.classops``; only the plan-unrolled front code is text (``writer.Writer``),
a function of ``codegen.tables.build_tables``' tables and the schedule's front order.
"""

from __future__ import annotations

import dataclasses

from .fronts import FACTOR_X, FRONT_BLOCK_DIM, SOURCE_DIAGONAL, SOURCE_MESSAGE, SOURCE_SLOT
from .writer import Writer, write_module

_IDENTITY = "wp.identity(n=6, dtype=wp.float32)"
# parameters of every generated front kernel and function: the arrays, then the step's and the
# resolve's own (after the arrays), and the argument names that pass them on
_ARRAYS = "work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector)"
_OWN = {"step": ", flags: wp.array2d(dtype=wp.int32)",
        "resolve": ", inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32)"}
_PASS = {"step": "work, X, S, flags", "resolve": "work, X, S, inject, rhs_in"}
# the serial resolve kernel's column axis (``fronts.Columns``: each column's slab shifts and its injected values)
_COLUMNS = ", dr: wp.array(dtype=wp.int32), ds: wp.array(dtype=wp.int32), first: int, width: int, active: wp.array(dtype=wp.int32)"
_OPS = ("factor", "up", "store", "load", "down", "message")


class _Emitter:
    """Kernel body text of one plan's fronts from its tables (``codegen.tables.build_tables``)."""

    def __init__(self, T: dict, order, messages_in_registers: bool = True):
        """``order``: the fronts in upward order. ``messages_in_registers``: a front's message stays
        in registers for its parent (one thread runs both: serial); otherwise it is stored to its
        ``C`` segment and right-hand side and the parent loads it (LANES: another thread may)."""
        self.T = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in T.items()}
        self.order = list(order)
        self.in_registers = messages_in_registers
        t = self.T
        n_fronts = len(self.order)
        self.ne = t["front_ne"][:n_fronts]
        self.ns = t["front_ns"][:n_fronts]
        self.child_of_c = {}  # offset of a front's C segment -> that front
        for f in range(n_fronts):
            self.child_of_c[t["front_d"][f] + self.ne[f] ** 2 + self.ne[f] * self.ns[f]] = f
        self.sends = set()
        for s, kind in enumerate(t["src_kind"]):
            if kind == SOURCE_MESSAGE and s < t["front_src"][n_fronts]:
                self.sends.add(self.child_of_c[t["src_h"][s]])
        self.classes = sorted({(self.ne[f], self.ns[f]) for f in self.order})
        self.s_widths = set()  # widths d of the exact-shape S_b factors (_s{d}) the text uses
        self.E = {}  # front -> {entry: register of its chain}, set by _loads
        self.vector_sizes = set()  # lengths of _V{n} the recoveries use beyond the fronts' own
        self.held_words = {}  # solution word -> the register holding it, within one downward sweep
        # a column's shifts in the text (the serial resolve kernel's column axis): right-hand-side slab words,
        # solution words, injected values; empty where one column's words are the literal offsets
        self.rd = self.sd = self.dv = ""

    # -- pieces ------------------------------------------------------------------------------
    def _chain(self, e: int) -> str:
        """``E = F_1 ... F_k`` of entry ``e`` at its exact shape, ``6 x entry_k``: an ``S_b`` factor is
        ``6 x d`` (``_s{d}``), so a one-dof joint costs a column, not a padded 6x6 product. A chain
        whose ``S_b`` is not its last factor, or that is wider than the entry, keeps the padded form."""
        t = self.T
        c = t["entry_chain"][e]
        fr = t["entry_frame"][e]
        ks = range(t["chain_start"][c], t["chain_start"][c + 1])
        kinds = [t["factor_kind"][k] for k in ks]
        exact = all(kind == FACTOR_X for kind in kinds[:-1])
        width = 6 if not kinds or kinds[-1] == FACTOR_X else t["factor_d"][ks[-1]]
        exact = exact and width == t["entry_k"][e]
        factors = []
        for k in ks:
            b = t["factor_body"][k]
            if t["factor_kind"][k] == FACTOR_X:
                factors.append(f"X[i, {fr}, {b}]")
            elif exact:
                self.s_widths.add(t["factor_d"][k])
                factors.append(f"_s{t['factor_d'][k]}(S, i, {fr}, {t['factor_dof'][k]})")
            else:
                factors.append(f"_s_cols(S, i, {fr}, {t['factor_dof'][k]}, {t['factor_d'][k]})")
        return " @ ".join(factors) if factors else _IDENTITY

    def _held(self, s: int) -> bool:
        """Whether source ``s``'s values are loaded into registers ahead of its front (``_loads``):
        stored sources (slot, diagonal, matrix, and messages not passed in registers) up to 6 wide."""
        return (self.T["src_kind"][s] != SOURCE_MESSAGE or not self.in_registers) and self.T["src_w"][s] <= 6

    def _register_message(self, s: int) -> bool:
        return self.T["src_kind"][s] == SOURCE_MESSAGE and self.in_registers

    def _h(self, s: int, r: str, c: str) -> str:
        """Element ``(r, c)`` of source ``s``'s quadratic (not diagonal)."""
        t = self.T
        if self._register_message(s):
            return f"M{self.child_of_c[t['src_h'][s]]}[{r}, {c}]"
        if self._held(s):
            return f"H{s}[{r}, {c}]"
        return f"work[i, {t['src_h'][s]} + ({r}) * {t['src_w'][s]} + {c}]"

    def _h_any(self, s: int, r: str, c: str) -> str:
        """Element ``(r, c)`` of any source's quadratic, a diagonal one included."""
        if self.T["src_kind"][s] == SOURCE_DIAGONAL:
            return f"wp.where(({r}) == ({c}), {self._d(s, r)}, 0.0)"
        return self._h(s, r, c)

    def _d(self, s: int, k: str) -> str:
        """Diagonal element ``k`` of a ``SOURCE_DIAGONAL`` source."""
        return f"D{s}[{k}]" if self._held(s) else f"work[i, {self.T['src_h'][s]} + {k}]"

    def _g(self, s: int, r: str) -> str | None:
        t = self.T
        kind = t["src_kind"][s]
        if self._register_message(s):
            return f"m{self.child_of_c[t['src_h'][s]]}[{r}]"
        if kind in (SOURCE_SLOT, SOURCE_MESSAGE):
            shift = self.rd if kind == SOURCE_MESSAGE else ""  # a stored message is the column's, a residual's g every column's
            return f"G{s}[{r}]" if self._held(s) else f"work[i, {t['src_g'][s]}{shift} + {r}]"
        return None

    def _entries(self, s: int):
        t = self.T
        for e in range(t["src_entry"][s], t["src_entry"][s + 1]):
            lo, hi = t["entry_lo"][e], t["entry_hi"][e]
            yield e, lo, hi - lo, t["entry_k"][e], t["entry_col"][e], t["entry_chain"][e] >= 0

    def _loads(self, w: Writer, f: int, refactor: bool):
        """Front ``f``'s inputs into registers: its chains ``E`` (from ``X`` and ``S``) and its held
        sources' ``H`` / diagonal (``refactor``) and ``g``. The text emits them one front ahead of
        their use, before the previous front's stores, so the loads overlap that front's arithmetic
        (the compiler cannot move a load above a store to the same array by itself)."""
        t = self.T
        srcs = range(t["front_src"][f], t["front_src"][f + 1])
        E, names = {}, {}  # entry -> its chain's register; chain text -> register (equal chains share one)
        for s in srcs:
            for e, *_rest, chained in self._entries(s):
                if chained:
                    text = self._chain(e)
                    if text not in names:
                        names[text] = f"E{e}"
                        w(f"E{e} = {text}")
                    E[e] = names[text]
        self.E[f] = E
        for s in srcs:
            if not self._held(s):
                continue
            kind, width = t["src_kind"][s], t["src_w"][s]
            if refactor and kind == SOURCE_DIAGONAL:
                w(f"D{s} = wp.spatial_vector()")
                with w.block(f"for r in range({width}):"):
                    w(f"D{s}[r] = work[i, {t['src_h'][s]} + r]")
            elif refactor:
                w(f"H{s} = wp.spatial_matrix()")
                with w.block(f"for r in range({width}):"), w.block(f"for c in range({width}):"):
                    w(f"H{s}[r, c] = work[i, {t['src_h'][s]} + r * {width} + c]")
            if kind in (SOURCE_SLOT, SOURCE_MESSAGE):
                w(f"G{s} = wp.spatial_vector()")
                with w.block(f"for r in range({width}):"):
                    w(f"G{s}[r] = work[i, {t['src_g'][s]}{self.rd if kind == SOURCE_MESSAGE else ''} + r]")

    def _diagonal(self, w: Writer, s: int, la: int, na: int, lb: int, nb: int, target: str, ra: int, cb: int, op: str):
        """``target[ra + (k - la), cb + (k - lb)] op diag_k`` over the diagonal of a ``SOURCE_DIAGONAL``
        source ``s`` shared by slot rows ``la .. la + na`` and columns ``lb .. lb + nb``."""
        lo, hi = max(la, lb), min(la + na, lb + nb)
        if hi > lo:
            with w.block(f"for t in range({hi - lo}):"):
                w(f"{target}[{ra + lo - la} + t, {cb + lo - lb} + t] {op} {self._d(s, f'{lo} + t')}")

    def _hab(self, w: Writer, s: int, la: int, ra: int, lb: int, rb: int):
        """``Hab = H[la:la+ra, lb:lb+rb]`` into a 6x6 register matrix."""
        w("Hab = wp.spatial_matrix()")
        if self.T["src_kind"][s] == SOURCE_DIAGONAL:
            self._diagonal(w, s, la, ra, lb, rb, "Hab", 0, 0, "=")
            return
        with w.block(f"for r in range({ra}):"), w.block(f"for c in range({rb}):"):
            w(f"Hab[r, c] = {self._h(s, f'{la} + r', f'{lb} + c')}")

    def _matrix(self, w: Writer, f: int, s: int, E: dict):
        """``A_f += sum over entry pairs E_a^T H_ab E_b`` of source ``s`` (eq. 3)."""
        diag = self.T["src_kind"][s] == SOURCE_DIAGONAL
        entries = list(self._entries(s))
        for a, (ea, la, ra, ka, ca, cha) in enumerate(entries):
            for b, (eb, lb, rb, kb, cb, chb) in enumerate(entries):
                small = (cha or chb) and ra <= 6 and rb <= 6
                if small and b < a:
                    continue  # added as the transpose of pair (b, a): H is symmetric
                if not (cha or chb):
                    if diag:
                        self._diagonal(w, s, la, ka, lb, kb, f"A{f}", ca, cb, "+=")
                        continue
                    with w.block(f"for p in range({ka}):"), w.block(f"for q in range({kb}):"):
                        w(f"A{f}[{ca} + p, {cb} + q] += {self._h(s, f'{la} + p', f'{lb} + q')}")
                    continue
                if small:  # E_a^T H_ab E_b at exact shapes (k_a x 6)(6 x 6)(6 x k_b)
                    self._hab(w, s, la, ra, lb, rb)
                    rhs = f"(Hab @ {E[eb]})" if chb else "Hab"
                    M = f"M_{ka if cha else 6}_{kb if chb else 6}"  # one name per shape (Warp's SSA keeps a name's type)
                    w(f"{M} = wp.transpose({E[ea]}) @ {rhs}" if cha else f"{M} = {rhs}")
                    with w.block(f"for p in range({ka}):"), w.block(f"for q in range({kb}):"):
                        w(f"A{f}[{ca} + p, {cb} + q] += {M}[p, q]")
                        if b > a:
                            w(f"A{f}[{cb} + q, {ca} + p] += {M}[p, q]")
                    continue
                # a chained entry against an unchained one wider than 6: sum over the slot rows
                with w.block(f"for p in range({ka}):"), w.block(f"for q in range({kb}):"):
                    w("acc = float(0.0)")
                    if cha:
                        with w.block(f"for r in range({ra}):"):
                            w(f"acc += {E[ea]}[r, p] * {self._h_any(s, f'{la} + r', f'{lb} + q')}")
                    else:
                        with w.block(f"for c in range({rb}):"):
                            w(f"acc += {self._h_any(s, f'{la} + p', f'{lb} + c')} * {E[eb]}[c, q]")
                    w(f"A{f}[{ca} + p, {cb} + q] += acc")

    def _rhs(self, w: Writer, f: int, s: int, E: dict, inject: bool):
        """``h_f += E_a^T (g_s + injected v)`` over the entries of source ``s`` (eq. 3; ``s`` is also
        the source's index in the injection table)."""
        message = self.T["src_kind"][s] == SOURCE_MESSAGE
        inj = inject and not message
        for ea, la, ra, ka, ca, cha in self._entries(s):
            g = self._g(s, f"{la} + r")
            if g is None and not inj:
                continue
            if cha and ra <= 6:
                w("gv = wp.spatial_vector()")
                if g is not None:
                    with w.block(f"for r in range({ra}):"):
                        w(f"gv[r] = {g}")
                if inj:
                    with w.block(f"if inject[{s}] >= 0:"), w.block(f"for r in range({ra}):"):
                        w(f"gv[r] += rhs_in[i, inject[{s}]{self.dv} + {la} + r]")
                w(f"tv{ka} = wp.transpose({E[ea]}) * gv")
                with w.block(f"for p in range({ka}):"):
                    w(f"h{f}[{ca} + p] += tv{ka}[p]")
                continue
            if cha:
                terms = ([g] if g is not None else []) + (
                    [f"wp.where(inject[{s}] >= 0, rhs_in[i, wp.max(inject[{s}], 0){self.dv} + {la} + r], 0.0)"] if inj else [])
                with w.block(f"for p in range({ka}):"):
                    w("acc = float(0.0)")
                    with w.block(f"for r in range({ra}):"):
                        w(f"acc += {E[ea]}[r, p] * ({' + '.join(terms)})")
                    w(f"h{f}[{ca} + p] += acc")
                continue
            if g is not None:
                with w.block(f"for p in range({ka}):"):
                    w(f"h{f}[{ca} + p] += {self._g(s, f'{la} + p')}")
            if inj:
                with w.block(f"if inject[{s}] >= 0:"), w.block(f"for p in range({ka}):"):
                    w(f"h{f}[{ca} + p] += rhs_in[i, inject[{s}]{self.dv} + {la} + p]")

    def _front_up(self, w: Writer, f: int, refactor: bool):
        t = self.T
        ne, ns = self.ne[f], self.ns[f]
        n, c = ne + ns, f"{ne}_{ns}"
        srcs = range(t["front_src"][f], t["front_src"][f + 1])
        w(f"# front {f}: (n_e {ne}; n_s {ns}), {len(srcs)} sources (inputs loaded by _loads)")
        E = self.E[f]
        if refactor:
            w(f"A{f} = _M{n}()")
            for s in srcs:
                self._matrix(w, f, s, E)
        else:
            w(f"A{f} = _load_{c}(work, i, {t['front_d'][f]})")
        w(f"h{f} = _V{n}()")
        for s in srcs:
            self._rhs(w, f, s, E, inject=not refactor)
        if refactor:
            w(f"A{f}, bad = _factor_{c}(A{f})", f"flags[i, {f}] = bad")
        w(f"h{f} = _up_{c}(A{f}, h{f})")
        if refactor:
            w(f"_store_{c}(work, i, {t['front_d'][f]}, A{f}, {t['front_rhs'][f]}, h{f})")
        else:
            with w.block(f"for r in range({ne}):"):
                w(f"work[i, {t['front_rhs'][f]}{self.rd} + r] = h{f}[r]")
        if f in self.sends and self.in_registers:
            w(f"M{f}, m{f} = _message_{c}(A{f}, h{f})")
        elif f in self.sends:  # stored for the parent: C (refactoring only) and m after y
            c0 = t["front_d"][f] + ne * ne + ne * ns
            with w.block(f"for a in range({ns}):"):
                w(f"work[i, {t['front_rhs'][f] + ne}{self.rd} + a] = h{f}[{ne} + a]")
                if refactor:
                    with w.block(f"for b in range({ns}):"):
                        w(f"work[i, {c0} + a * {ns} + b] = A{f}[{ne} + a, {ne} + b]")

    def _down_loads(self, w: Writer, f: int, has_x: bool):
        """Front ``f``'s downward inputs into registers: its stored ``L | Z`` and ``y``, and the
        ``X`` and ``S_b`` of its recoveries (emitted one front ahead, like ``_loads``)."""
        t = self.T
        ne, ns = self.ne[f], self.ns[f]
        w(f"F{f} = _load_{ne}_{ns}(work, i, {t['front_d'][f]})", f"Y{f} = _V{ne}()")
        with w.block(f"for r in range({ne}):"):
            w(f"Y{f}[r] = work[i, {t['front_rhs'][f]}{self.rd} + r]")
        for k in range(t["front_rec"][f], t["front_rec"][f + 1]):
            if has_x and t["rec_parent"][k] >= 0:
                w(f"XR{k} = X[i, {t['rec_frame'][k]}, {t['rec_body'][k]}]")
            if t["rec_tangent"][k] >= 0:
                d = t["rec_d"][k]
                if d == 1:
                    w(f"SR{k} = S[i, {t['rec_frame'][k]}, {t['rec_dof'][k]}]")
                else:
                    self.s_widths.add(d)
                    self.vector_sizes.add(d)
                    w(f"SR{k} = _s{d}(S, i, {t['rec_frame'][k]}, {t['rec_dof'][k]})")

    def _word(self, o: int, n: int = 1) -> list[str]:
        """Solution words ``o .. o + n``: the registers that computed them in this sweep, else loads."""
        return [self.held_words.get(o + r, f"work[i, {o + r}{self.sd}]") for r in range(n)]

    def _front_down(self, w: Writer, f: int, has_x: bool):
        """``e = -L^-T (y + Z s)`` and the recoveries ``x = X x_parent + S u`` of front ``f``, from
        registers: its loads (``_down_loads``) and the words this sweep computed (``held_words``);
        every solution word is also stored."""
        t = self.T
        ne, ns = self.ne[f], self.ns[f]
        sep = ""
        if ns:
            w(f"s{f} = _V{ns}()")
            for k, off in enumerate(t["sep_off"][t["front_sep"][f]:t["front_sep"][f + 1]]):
                if off >= 0:
                    w(f"s{f}[{k}] = {self._word(off)[0]}")
            sep = f", s{f}"
        sol = t["front_sol"][f]
        w(f"e{f} = _down_{ne}_{ns}(F{f}, Y{f}{sep})")
        with w.block(f"for r in range({ne}):"):
            w(f"work[i, {sol}{self.sd} + r] = e{f}[r]")
        self.held_words.update({sol + r: f"e{f}[{r}]" for r in range(ne)})
        for k in range(t["front_rec"][f], t["front_rec"][f + 1]):
            p = t["rec_parent"][k]
            if p >= 0:
                w(f"xp = wp.spatial_vector({', '.join(self._word(p, 6))})")
                w(f"x{k} = XR{k} * xp" if has_x else f"x{k} = xp")
            else:
                w(f"x{k} = wp.spatial_vector()")
            u = t["rec_tangent"][k]
            if u >= 0:
                d = t["rec_d"][k]
                vals = self._word(u, d)
                w(f"x{k} = x{k} + SR{k} * {vals[0] if d == 1 else f'_V{d}(' + ', '.join(vals) + ')'}")
            with w.block("for r in range(6):"):
                w(f"work[i, {t['rec_twist'][k]}{self.sd} + r] = x{k}[r]")
            self.held_words.update({t["rec_twist"][k] + r: f"x{k}[{r}]" for r in range(6)})

    # -- module ------------------------------------------------------------------------------
    @staticmethod
    def _pipelined(fronts: list, load, run):
        """``run(f)`` for every front in order, with ``load(f)`` emitted one front ahead of it."""
        if fronts:
            load(fronts[0])
        for k, f in enumerate(fronts):
            if k + 1 < len(fronts):
                load(fronts[k + 1])
            run(f)

    def _up_sweep(self, w: Writer, refactor: bool):
        """Every front up in the schedule's order, each front's inputs loaded one front ahead."""
        self._pipelined(self.order, lambda f: self._loads(w, f, refactor), lambda f: self._front_up(w, f, refactor))

    def _down_sweep(self, w: Writer, has_x: bool):
        """Every front down in reverse order, each front's inputs loaded one front ahead."""
        self.held_words = {}
        self._pipelined(list(reversed(self.order)), lambda f: self._down_loads(w, f, has_x), lambda f: self._front_down(w, f, has_x))

    def text(self, kind: str) -> str:
        """The serial module of one kernel: ``step_kernel`` (``kind="step"``) or ``resolve_kernel``."""
        has_x = bool(self.T["has_x"])
        w = Writer()
        if kind == "step":
            with w.definition("@wp.kernel", f"step_kernel({_ARRAYS}{_OWN['step']})",
                              "Serial schedule, this plan only: every front assembled, factored and swept up, then down."):
                w("i = wp.tid()")
                self._up_sweep(w, refactor=True)
                self._down_sweep(w, has_x)
        else:
            with w.definition("@wp.kernel", f"resolve_kernel({_ARRAYS}{_OWN['resolve']}{_COLUMNS})",
                              "Right-hand sides only (with A^T v injected) on the stored factors, up then down: "
                              "dim = (B, columns), column col in its slabs (dr, ds), its values (first + col) * width on; "
                              "only instance i's active columns (first + col < active[i])."):
                w("i, col = wp.tid()", "if first + col >= active[i]:", "    return", "rd = dr[col]", "sd = ds[col]",
                  "dv = (first + col) * width")
                self.rd, self.sd, self.dv = " + rd", " + sd", " + dv"
                try:
                    self._up_sweep(w, refactor=False)
                    self._down_sweep(w, has_x)
                finally:
                    self.rd = self.sd = self.dv = ""
        return self._head().text() + "\n\n" + w.text()

    def lanes_text(self, levels, k: int, block: int, kind: str, barrier: bool) -> str:
        """The instance-blocks module of one kernel (``Schedule.instance_blocks``, see ``codegen.lanes``):
        ``kind`` ``"step"`` or ``"resolve"``; ``barrier``: the CUDA driver (a block barrier after each
        level), else the CPU driver (``*_sequential``: the lanes of each level in order). Per front an
        upward function of that kind and a downward function, per level a dispatch on the lane's front
        slot."""
        has_x = bool(self.T["has_x"])
        refactor = kind == "step"
        w = Writer()
        for f in self.order:
            with w.definition("@wp.func", f"_{kind}_up_{f}({_ARRAYS}{_OWN[kind]}, i: int)"):
                self._loads(w, f, refactor)
                self._front_up(w, f, refactor)
            with w.definition("@wp.func", f"_down_front_{f}({_ARRAYS}, i: int)"):
                self.held_words = {}  # words of other fronts may come from other threads: load them
                self._down_loads(w, f, has_x)
                self._front_down(w, f, has_x)

        def level_function(name: str, params: str, level, call) -> None:
            with w.definition("@wp.func", f"{name}({params}, i: int, j: int)"):
                for slot, f in enumerate(level):
                    with w.block(f"{'if' if slot == 0 else 'elif'} j == {slot}:"):
                        w(call(f))

        phases = []
        for u, level in enumerate(levels):
            phases.append((f"_{kind}_up_level_{u}", _PASS[kind]))
            level_function(phases[-1][0], f"{_ARRAYS}{_OWN[kind]}", level, lambda f: f"_{kind}_up_{f}({_PASS[kind]}, i)")
        for d, level in enumerate(reversed(levels)):  # the downward levels, parents first
            phases.append((f"_down_level_{d}", "work, X, S"))
            level_function(phases[-1][0], _ARRAYS, level, lambda f: f"_down_front_{f}(work, X, S, i)")
        if barrier:
            with w.definition(f"@wp.kernel(launch_bounds={block})  # at most 65536 / {block} registers per thread",
                              f"{kind}_kernel({_ARRAYS}{_OWN[kind]})",
                              f"Instance blocks (CUDA: dim = blocks x {block}, block_dim {block}): {kind}, a barrier after each level."):
                w(f"i, j = lane_work(wp.tid(), {k}, {block}, work.shape[0])")
                for name, args in phases:
                    w(f"{name}({args}, i, j)", "block_barrier()")
        else:
            with w.definition("@wp.kernel", f"{kind}_kernel_sequential({_ARRAYS}{_OWN[kind]})",
                              f"{kind}_kernel on the CPU (dim = blocks): the lanes of each level in order."):
                w("b = wp.tid()")
                for name, args in phases:
                    with w.block(f"for lane in range({block}):"):
                        w(f"i, j = lane_work(b * {block} + lane, {k}, {block}, work.shape[0])", f"{name}({args}, i, j)")
        head = self._head(block_dim=block, imports=["from newton_branch.codegen.lanes import block_barrier, lane_work"])
        return head.text() + "\n\n" + w.text()

    def _head(self, block_dim: int = FRONT_BLOCK_DIM, imports=()) -> Writer:
        """Imports, module options, and the register types and class operators the body (written
        first) uses, bound from ``codegen.classops``."""
        sizes = set()
        for ne, ns in self.classes:
            sizes |= {ne, ne + ns} | ({ns} if ns else set())
        sizes |= self.vector_sizes
        w = Writer()
        w("import warp as wp", "", "from newton_branch.codegen import classops", *imports, "",
          "# forward only (no adjoint code); loops stay loops with literal bounds, for the C++/CUDA compiler to unroll",
          f'wp.set_module_options({{"enable_backward": False, "max_unroll": 1, "block_dim": {block_dim}}})', "")
        for n in sorted(sizes):
            w(f"_M{n} = classops.matrix({n})", f"_V{n} = classops.vector({n})")
        w("_s_cols = classops.motion_subspace_padded")
        for d in sorted(self.s_widths):
            w(f"_s{d} = classops.motion_subspace({d})")
        for ne, ns in self.classes:
            w(f"_ops_{ne}_{ns} = classops.front_ops({ne}, {ns})")
            w(*(f"_{op}_{ne}_{ns} = _ops_{ne}_{ns}.{op}" for op in _OPS if op != "message" or ns))
        return w


KINDS = ("step", "resolve")  # the kernels of a plan: step() / factor(), and solve() on the stored factors


def _text(host_tables: dict, schedule, kind: str, barrier: bool) -> str:
    """The text of the plan-specialised module of kernel ``kind`` for a serial or instance-blocks ``schedule``."""
    if schedule.kind == "serial":
        return _Emitter(host_tables, schedule.groups[0]).text(kind)
    if schedule.kind == "instance_blocks":
        levels = [[schedule.groups[g][0] for g in launch] for launch in schedule.launches]
        order = [f for level in levels for f in level]
        return _Emitter(host_tables, order, messages_in_registers=False).lanes_text(levels, schedule.k, schedule.block_dim, kind, barrier)
    raise ValueError(f"specialized: the {schedule.kind} schedule has no plan-specialised THREAD or LANES module (serial, instance_blocks)")


def module(host_tables: dict, schedule, provenance, kind: str = "step", barrier: bool = True):
    """Generate, write and import the plan-specialised module of one kernel of a serial or instance-blocks
    ``schedule``; returns its ``GeneratedFile``.

    Args:
        host_tables: The plan's tables from ``codegen.tables.build_tables`` (numpy int32 arrays).
        schedule: ``Schedule.serial`` (fronts in its upward order) or ``Schedule.instance_blocks`` (its levels,
            ``k`` instances and ``block_dim`` threads per block).
        provenance: The plan and schedule it is made for (``writer.Provenance``).
        kind: ``"step"`` (``step_kernel``: assemble, factor, up, down) or ``"resolve"`` (``resolve_kernel``:
            right-hand sides on the stored factors). One kernel per module, so a solver compiles only
            the kernels it launches (NVRTC's time grows faster than a straight-line kernel's length).
        barrier: Instance blocks: the CUDA driver (``{kind}_kernel``, a block barrier per level), else the
            CPU driver (``{kind}_kernel_sequential``); ignored for serial.
    """
    text = _text(host_tables, schedule, kind, barrier)
    return write_module(dataclasses.replace(provenance, generator=__name__, kind=schedule.kind), text)


# Cold NVRTC seconds of one step-kernel module against the bytes of its text; the fit and its measurements:
# docs/decisions.md ("The compile-time model").
COMPILE_MODEL = {"serial": (5.0, 15_057, 2.2), "instance_blocks": (3.0, 22_895, 1.45)}  # seconds = a * (bytes / b0) ** p
# The same on the GPU machine (where a CUDA compile runs; the compile bound compares it with native's first call
# there): serial fitted to the G1 (74 KB, 71 s) and H1 (127 KB, 161 s) measured on an NVIDIA H200 machine
# (docs/decisions.md, "The compile bound"; smaller modules compile faster than this curve); instance-blocks not
# measured there yet, so the 2-core CPU's constants stand (an upper bound).
GPU_MACHINE_COMPILE_MODEL = {"serial": (71.0, 73_571, 1.49), "instance_blocks": COMPILE_MODEL["instance_blocks"]}


def text_bytes(plan, schedule, resolve: bool = True, kind: str = "step") -> int:
    """Bytes of the plan-specialised module of kernel ``kind`` (``step`` by default: what ``step()`` and
    ``factor()`` compile) that ``br.compile(plan, schedule, specialize=True)`` generates on CUDA for a
    serial or instance-blocks ``schedule``, without writing or importing it (pure text)."""
    from .tables import build_tables, workspace_layout

    host, _ = build_tables(plan, workspace_layout(plan), resolve=resolve)
    return len(_text(host, schedule, kind, barrier=True).encode())


def predicted_compile_seconds(kind: str, n_bytes: int, machine: str = "gpu") -> float:
    """Cold NVRTC seconds (sm_90) of a plan-specialised ``kind`` module of ``n_bytes`` of text on the GPU
    machine (``machine="gpu"``, ``GPU_MACHINE_COMPILE_MODEL``) or the 2-core development CPU
    (``"cpu-2core"``, ``COMPILE_MODEL``)."""
    if machine not in ("gpu", "cpu-2core"):
        raise ValueError(f"predicted_compile_seconds: machine {machine!r}; choose 'gpu' or 'cpu-2core'")
    a, b0, power = (GPU_MACHINE_COMPILE_MODEL if machine == "gpu" else COMPILE_MODEL)[kind]
    return a * (n_bytes / b0) ** power
