"""Plan-specialised serial kernels (``br.compile(..., specialize=True)``): one kernel per (plan, launch).

The serial schedule's table-driven ``fused_kernel`` (``codegen.fronts``) reads every offset, width
and recipe from ``FrontTables`` at run time and passes messages through the workspace. Here the
same tables are lowered once more, into the text of a kernel with the fronts in postorder as
straight-line code: every offset, width, source and factor chain is a literal, each front lives in
a register matrix ``A_f`` (``n x n``, ``n = n_e + n_s``) and right-hand side ``h_f``, and a front's
message ``(M_f, m_f)`` stays in registers until its parent assembles it. Factors ``L | Z`` and the
upward solutions ``y`` are stored in the workspace for the downward sweep and for later solves.

Two kernels per plan: ``step_kernel`` (assemble, factor, up, down; ``step()`` and ``factor()``) and
``resolve_kernel`` (right-hand sides only, with a response ``A^T v`` injected, on the stored factors;
``solve()``). The per-class operators are generated with literal sizes, so Warp unrolls their loops
up to ``wp.config.max_unroll``. Nothing here re-decides the plan: the text is a function of the
tables of ``codegen.tables.build_tables`` and the schedule's front order.
"""

from __future__ import annotations

from .fronts import (
    FACTOR_X,
    FRONT_BLOCK_DIM,
    SOURCE_DIAGONAL,
    SOURCE_MESSAGE,
    SOURCE_SLOT,
)
import dataclasses

from .writer import write_module

_IDENTITY = "wp.identity(n=6, dtype=wp.float32)"
# parameters of every generated front kernel and function: the arrays, then the step's and the
# resolve's own (after the arrays), and the argument names that pass them on
_ARRAYS = "work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix), S: wp.array3d(dtype=wp.spatial_vector)"
_OWN = {"step": ", flags: wp.array2d(dtype=wp.int32)",
        "resolve": ", inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32)"}
_PASS = {"step": "work, X, S, flags", "resolve": "work, X, S, inject, rhs_in"}


def _class_funcs(ne: int, ns: int) -> list[str]:
    """Register operators of the front class ``(n_e; n_s)`` (eqs. 4-6), sizes literal."""
    n = ne + ns
    c = f"{ne}_{ns}"
    out = [f'''
@wp.func
def _factor_{c}(A: _M{n}):
    """L = chol(D), Z = L^-1 G, C - Z^T Z in place; returns (A, 1 if a pivot was not positive)."""
    bad = int(0)
    for j in range({ne}):
        piv = A[j, j]
        for k in range(j):
            piv -= A[j, k] * A[j, k]
        if not (piv > 0.0):
            bad = 1
        ljj = wp.sqrt(piv)
        A[j, j] = ljj
        for r in range(j + 1, {ne}):
            v = A[r, j]
            for k in range(j):
                v -= A[r, k] * A[j, k]
            A[r, j] = v / ljj
''']
    if ns:
        out.append(f'''    for c in range({ns}):
        for r in range({ne}):
            v = A[r, {ne} + c]
            for k in range(r):
                v -= A[r, k] * A[k, {ne} + c]
            A[r, {ne} + c] = v / A[r, r]
    for a in range({ns}):
        for b in range({ns}):
            v = A[{ne} + a, {ne} + b]
            for k in range({ne}):
                v -= A[k, {ne} + a] * A[k, {ne} + b]
            A[{ne} + a, {ne} + b] = v
''')
    out.append(f'''    return A, bad


@wp.func
def _up_{c}(A: _M{n}, h: _V{n}):
    """y = L^-1 h, m = c - Z^T y in place over [h; c] (eq. 5)."""
    for r in range({ne}):
        v = h[r]
        for k in range(r):
            v -= A[r, k] * h[k]
        h[r] = v / A[r, r]
''')
    if ns:
        out.append(f'''    for a in range({ns}):
        v = h[{ne} + a]
        for k in range({ne}):
            v -= A[k, {ne} + a] * h[k]
        h[{ne} + a] = v
''')
    out.append(f'''    return h


@wp.func
def _store_{c}(work: wp.array2d(dtype=wp.float32), i: int, d0: int, A: _M{n}, r0: int, h: _V{n}):
    """Write L (lower, row-major n_e x n_e), Z (n_e x n_s) and y (n_e) to the workspace."""
    for r in range({ne}):
        for k in range(r + 1):
            work[i, d0 + r * {ne} + k] = A[r, k]
        work[i, r0 + r] = h[r]
''')
    if ns:
        out.append(f'''        for k in range({ns}):
            work[i, d0 + {ne * ne} + r * {ns} + k] = A[r, {ne} + k]
''')
    out.append(f'''

@wp.func
def _load_{c}(work: wp.array2d(dtype=wp.float32), i: int, d0: int):
    """L and Z of a stored factorization as a register front."""
    A = _M{n}()
    for r in range({ne}):
        for k in range(r + 1):
            A[r, k] = work[i, d0 + r * {ne} + k]
''')
    if ns:
        out.append(f'''        for k in range({ns}):
            A[r, {ne} + k] = work[i, d0 + {ne * ne} + r * {ns} + k]
''')
    out.append("    return A\n")
    sep_arg = f", s: _V{ns}" if ns else ""
    out.append(f'''

@wp.func
def _down_{c}(A: _M{n}, y: _V{ne}{sep_arg}):
    """e = -L^-T (y + Z s) (eq. 6) from a stored factorization in registers (``_load``)."""
    e = _V{ne}()
    for r in range({ne}):
        v = y[r]
''')
    if ns:
        out.append(f'''        for k in range({ns}):
            v += A[r, {ne} + k] * s[k]
''')
    out.append(f'''        e[r] = v
    for jj in range({ne}):
        j = {ne - 1} - jj
        v = e[j]
        for k in range(j + 1, {ne}):
            v -= A[k, j] * e[k]
        e[j] = v / A[j, j]
    return -e
''')
    if ns:
        out.append(f'''

@wp.func
def _message_{c}(A: _M{n}, h: _V{n}):
    """The front's message (M_f, m_f): the Schur complement and its right-hand side."""
    M = _M{ns}()
    m = _V{ns}()
    for a in range({ns}):
        m[a] = h[{ne} + a]
        for b in range({ns}):
            M[a, b] = A[{ne} + a, {ne} + b]
    return M, m
''')
    return out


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

    def _d(self, s: int, k: str) -> str:
        """Diagonal element ``k`` of a ``SOURCE_DIAGONAL`` source."""
        return f"D{s}[{k}]" if self._held(s) else f"work[i, {self.T['src_h'][s]} + {k}]"

    def _g(self, s: int, r: str) -> str | None:
        t = self.T
        kind = t["src_kind"][s]
        if self._register_message(s):
            return f"m{self.child_of_c[t['src_h'][s]]}[{r}]"
        if kind in (SOURCE_SLOT, SOURCE_MESSAGE):
            return f"G{s}[{r}]" if self._held(s) else f"work[i, {t['src_g'][s]} + {r}]"
        return None

    def _loads(self, L: list, f: int, refactor: bool, ind: str = "    "):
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
                        L.append(f"{ind}E{e} = {text}")
                    E[e] = names[text]
        self.E[f] = E
        for s in srcs:
            if not self._held(s):
                continue
            kind, w = t["src_kind"][s], t["src_w"][s]
            if refactor and kind == SOURCE_DIAGONAL:
                L.append(f"{ind}D{s} = wp.spatial_vector()")
                L.append(f"{ind}for r in range({w}):")
                L.append(f"{ind}    D{s}[r] = work[i, {t['src_h'][s]} + r]")
            elif refactor:
                L.append(f"{ind}H{s} = wp.spatial_matrix()")
                L.append(f"{ind}for r in range({w}):")
                L.append(f"{ind}    for c in range({w}):")
                L.append(f"{ind}        H{s}[r, c] = work[i, {t['src_h'][s]} + r * {w} + c]")
            if kind in (SOURCE_SLOT, SOURCE_MESSAGE):
                L.append(f"{ind}G{s} = wp.spatial_vector()")
                L.append(f"{ind}for r in range({w}):")
                L.append(f"{ind}    G{s}[r] = work[i, {t['src_g'][s]} + r]")

    def _entries(self, s: int):
        t = self.T
        for e in range(t["src_entry"][s], t["src_entry"][s + 1]):
            lo, hi = t["entry_lo"][e], t["entry_hi"][e]
            yield e, lo, hi - lo, t["entry_k"][e], t["entry_col"][e], t["entry_chain"][e] >= 0

    def _diagonal(self, L: list, s: int, la: int, na: int, lb: int, nb: int, target: str, ra: int, cb: int, op: str, ind: str):
        """``target[ra + (k - la), cb + (k - lb)] op diag_k`` over the diagonal of a ``SOURCE_DIAGONAL``
        source ``s`` shared by slot rows ``la .. la + na`` and columns ``lb .. lb + nb``."""
        lo, hi = max(la, lb), min(la + na, lb + nb)
        if hi > lo:
            L.append(f"{ind}for t in range({hi - lo}):")
            L.append(f"{ind}    {target}[{ra + lo - la} + t, {cb + lo - lb} + t] {op} {self._d(s, f'{lo} + t')}")

    def _hab(self, L: list, s: int, la: int, ra: int, lb: int, rb: int, ind: str):
        """``Hab = H[la:la+ra, lb:lb+rb]`` into a 6x6 register matrix."""
        L.append(f"{ind}Hab = wp.spatial_matrix()")
        if self.T["src_kind"][s] == SOURCE_DIAGONAL:
            self._diagonal(L, s, la, ra, lb, rb, "Hab", 0, 0, "=", ind)
            return
        L.append(f"{ind}for r in range({ra}):")
        L.append(f"{ind}    for c in range({rb}):")
        L.append(f"{ind}        Hab[r, c] = {self._h(s, f'{la} + r', f'{lb} + c')}")

    def _matrix(self, L: list, f: int, s: int, E: dict, ind: str):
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
                        self._diagonal(L, s, la, ka, lb, kb, f"A{f}", ca, cb, "+=", ind)
                        continue
                    L.append(f"{ind}for p in range({ka}):")
                    L.append(f"{ind}    for q in range({kb}):")
                    L.append(f"{ind}        A{f}[{ca} + p, {cb} + q] += {self._h(s, f'{la} + p', f'{lb} + q')}")
                    continue
                if small:  # E_a^T H_ab E_b at exact shapes (k_a x 6)(6 x 6)(6 x k_b)
                    self._hab(L, s, la, ra, lb, rb, ind)
                    rhs = f"(Hab @ {E[eb]})" if chb else "Hab"
                    M = f"M_{ka if cha else 6}_{kb if chb else 6}"  # one name per shape (Warp's SSA keeps a name's type)
                    L.append(f"{ind}{M} = wp.transpose({E[ea]}) @ {rhs}" if cha else f"{ind}{M} = {rhs}")
                    L.append(f"{ind}for p in range({ka}):")
                    L.append(f"{ind}    for q in range({kb}):")
                    L.append(f"{ind}        A{f}[{ca} + p, {cb} + q] += {M}[p, q]")
                    if b > a:
                        L.append(f"{ind}        A{f}[{cb} + q, {ca} + p] += {M}[p, q]")
                    continue
                # a chained entry against an unchained one wider than 6: sum over the slot rows
                L.append(f"{ind}for p in range({ka}):")
                L.append(f"{ind}    for q in range({kb}):")
                L.append(f"{ind}        acc = float(0.0)")
                if cha:
                    L.append(f"{ind}        for r in range({ra}):")
                    L.append(f"{ind}            acc += {E[ea]}[r, p] * {self._h_any(s, f'{la} + r', f'{lb} + q')}")
                else:
                    L.append(f"{ind}        for c in range({rb}):")
                    L.append(f"{ind}            acc += {self._h_any(s, f'{la} + p', f'{lb} + c')} * {E[eb]}[c, q]")
                L.append(f"{ind}        A{f}[{ca} + p, {cb} + q] += acc")

    def _h_any(self, s: int, r: str, c: str) -> str:
        if self.T["src_kind"][s] == SOURCE_DIAGONAL:
            return f"wp.where(({r}) == ({c}), {self._d(s, r)}, 0.0)"
        return self._h(s, r, c)

    def _rhs(self, L: list, f: int, s: int, E: dict, sidx: int, inject: bool, ind: str):
        """``h_f += E_a^T (g_s + injected v)`` over the entries of source ``s`` (eq. 3)."""
        message = self.T["src_kind"][s] == SOURCE_MESSAGE
        inj = inject and not message
        for ea, la, ra, ka, ca, cha in self._entries(s):
            g = self._g(s, f"{la} + r")
            if g is None and not inj:
                continue
            if cha and ra <= 6:
                L.append(f"{ind}gv = wp.spatial_vector()")
                if g is not None:
                    L.append(f"{ind}for r in range({ra}):")
                    L.append(f"{ind}    gv[r] = {g}")
                if inj:
                    L.append(f"{ind}if inject[{sidx}] >= 0:")
                    L.append(f"{ind}    for r in range({ra}):")
                    L.append(f"{ind}        gv[r] += rhs_in[i, inject[{sidx}] + {la} + r]")
                L.append(f"{ind}tv{ka} = wp.transpose({E[ea]}) * gv")
                L.append(f"{ind}for p in range({ka}):")
                L.append(f"{ind}    h{f}[{ca} + p] += tv{ka}[p]")
                continue
            if cha:
                terms = ([g] if g is not None else []) + ([f"wp.where(inject[{sidx}] >= 0, rhs_in[i, wp.max(inject[{sidx}], 0) + {la} + r], 0.0)"] if inj else [])
                L.append(f"{ind}for p in range({ka}):")
                L.append(f"{ind}    acc = float(0.0)")
                L.append(f"{ind}    for r in range({ra}):")
                L.append(f"{ind}        acc += {E[ea]}[r, p] * ({' + '.join(terms)})")
                L.append(f"{ind}    h{f}[{ca} + p] += acc")
                continue
            if g is not None:
                L.append(f"{ind}for p in range({ka}):")
                L.append(f"{ind}    h{f}[{ca} + p] += {self._g(s, f'{la} + p')}")
            if inj:
                L.append(f"{ind}if inject[{sidx}] >= 0:")
                L.append(f"{ind}    for p in range({ka}):")
                L.append(f"{ind}        h{f}[{ca} + p] += rhs_in[i, inject[{sidx}] + {la} + p]")

    def _front_up(self, L: list, f: int, refactor: bool, ind: str = "    "):
        t = self.T
        ne, ns = self.ne[f], self.ns[f]
        n, c = ne + ns, f"{ne}_{ns}"
        srcs = range(t["front_src"][f], t["front_src"][f + 1])
        L.append(f"{ind}# front {f}: (n_e {ne}; n_s {ns}), {len(srcs)} sources (inputs loaded by _loads)")
        E = self.E[f]
        if refactor:
            L.append(f"{ind}A{f} = _M{n}()")
            for s in srcs:
                self._matrix(L, f, s, E, ind)
        else:
            L.append(f"{ind}A{f} = _load_{c}(work, i, {t['front_d'][f]})")
        L.append(f"{ind}h{f} = _V{n}()")
        for s in srcs:
            self._rhs(L, f, s, E, s, inject=not refactor, ind=ind)
        if refactor:
            L.append(f"{ind}A{f}, bad = _factor_{c}(A{f})")
            L.append(f"{ind}flags[i, {f}] = bad")
        L.append(f"{ind}h{f} = _up_{c}(A{f}, h{f})")
        L.append(f"{ind}_store_{c}(work, i, {t['front_d'][f]}, A{f}, {t['front_rhs'][f]}, h{f})" if refactor else
                 f"{ind}for r in range({ne}):\n{ind}    work[i, {t['front_rhs'][f]} + r] = h{f}[r]")
        if f in self.sends and self.in_registers:
            L.append(f"{ind}M{f}, m{f} = _message_{c}(A{f}, h{f})")
        elif f in self.sends:  # stored for the parent: C (refactoring only) and m after y
            c0 = t["front_d"][f] + ne * ne + ne * ns
            L.append(f"{ind}for a in range({ns}):")
            L.append(f"{ind}    work[i, {t['front_rhs'][f] + ne} + a] = h{f}[{ne} + a]")
            if refactor:
                L.append(f"{ind}    for b in range({ns}):")
                L.append(f"{ind}        work[i, {c0} + a * {ns} + b] = A{f}[{ne} + a, {ne} + b]")

    def _down_loads(self, L: list, f: int, has_x: bool, ind: str = "    "):
        """Front ``f``'s downward inputs into registers: its stored ``L | Z`` and ``y``, and the
        ``X`` and ``S_b`` of its recoveries (emitted one front ahead, like ``_loads``)."""
        t = self.T
        ne, ns = self.ne[f], self.ns[f]
        L.append(f"{ind}F{f} = _load_{ne}_{ns}(work, i, {t['front_d'][f]})")
        L.append(f"{ind}Y{f} = _V{ne}()")
        L.append(f"{ind}for r in range({ne}):")
        L.append(f"{ind}    Y{f}[r] = work[i, {t['front_rhs'][f]} + r]")
        for k in range(t["front_rec"][f], t["front_rec"][f + 1]):
            if has_x and t["rec_parent"][k] >= 0:
                L.append(f"{ind}XR{k} = X[i, {t['rec_frame'][k]}, {t['rec_body'][k]}]")
            if t["rec_tangent"][k] >= 0:
                d = t["rec_d"][k]
                if d == 1:
                    L.append(f"{ind}SR{k} = S[i, {t['rec_frame'][k]}, {t['rec_dof'][k]}]")
                else:
                    self.s_widths.add(d)
                    self.vector_sizes.add(d)
                    L.append(f"{ind}SR{k} = _s{d}(S, i, {t['rec_frame'][k]}, {t['rec_dof'][k]})")

    def _word(self, o: int, n: int = 1) -> list[str]:
        """Solution words ``o .. o + n``: the registers that computed them in this sweep, else loads."""
        return [self.held_words.get(o + r, f"work[i, {o + r}]") for r in range(n)]

    def _front_down(self, L: list, f: int, has_x: bool, ind: str = "    "):
        """``e = -L^-T (y + Z s)`` and the recoveries ``x = X x_parent + S u`` of front ``f``, from
        registers: its loads (``_down_loads``) and the words this sweep computed (``held_words``);
        every solution word is also stored."""
        t = self.T
        ne, ns = self.ne[f], self.ns[f]
        sep = ""
        if ns:
            L.append(f"{ind}s{f} = _V{ns}()")
            for k, off in enumerate(t["sep_off"][t["front_sep"][f]:t["front_sep"][f + 1]]):
                if off >= 0:
                    L.append(f"{ind}s{f}[{k}] = {self._word(off)[0]}")
            sep = f", s{f}"
        sol = t["front_sol"][f]
        L.append(f"{ind}e{f} = _down_{ne}_{ns}(F{f}, Y{f}{sep})")
        L.append(f"{ind}for r in range({ne}):")
        L.append(f"{ind}    work[i, {sol} + r] = e{f}[r]")
        self.held_words.update({sol + r: f"e{f}[{r}]" for r in range(ne)})
        for k in range(t["front_rec"][f], t["front_rec"][f + 1]):
            p = t["rec_parent"][k]
            if p >= 0:
                L.append(f"{ind}xp = wp.spatial_vector({', '.join(self._word(p, 6))})")
                L.append(f"{ind}x{k} = XR{k} * xp" if has_x else f"{ind}x{k} = xp")
            else:
                L.append(f"{ind}x{k} = wp.spatial_vector()")
            u = t["rec_tangent"][k]
            if u >= 0:
                d = t["rec_d"][k]
                vals = self._word(u, d)
                L.append(f"{ind}x{k} = x{k} + SR{k} * {vals[0] if d == 1 else f'_V{d}(' + ', '.join(vals) + ')'}")
            L.append(f"{ind}for r in range(6):")
            L.append(f"{ind}    work[i, {t['rec_twist'][k]} + r] = x{k}[r]")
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

    def _up_sweep(self, L: list, refactor: bool):
        """Every front up in the schedule's order, each front's inputs loaded one front ahead."""
        self._pipelined(self.order, lambda f: self._loads(L, f, refactor), lambda f: self._front_up(L, f, refactor))

    def _down_sweep(self, L: list, has_x: bool):
        """Every front down in reverse order, each front's inputs loaded one front ahead."""
        self.held_words = {}
        self._pipelined(list(reversed(self.order)), lambda f: self._down_loads(L, f, has_x), lambda f: self._front_down(L, f, has_x))

    def text(self) -> str:
        has_x = bool(self.T["has_x"])
        body = ["", "", "@wp.kernel", f"def step_kernel({_ARRAYS}{_OWN['step']}):",
                '    """Serial schedule, this plan only: every front assembled, factored and swept up, then down."""',
                "    i = wp.tid()"]
        self._up_sweep(body, refactor=True)
        self._down_sweep(body, has_x)
        body += ["", "", "@wp.kernel",
                 f"def resolve_kernel({_ARRAYS}{_OWN['resolve']}):",
                 '    """Right-hand sides only (with A^T v injected) on the stored factors, up then down."""',
                 "    i = wp.tid()"]
        self._up_sweep(body, refactor=False)
        self._down_sweep(body, has_x)
        return "\n".join(self._head() + body) + "\n"

    def lanes_text(self, levels, k: int, block: int) -> str:
        """The instance-blocks module (``Schedule.instance_blocks``, see ``codegen.lanes``): per front an
        upward (step and resolve) and a downward function, per level a dispatch on the lane's front
        slot, and per kernel a CUDA driver (a block barrier after each level) and a CPU driver
        (``*_sequential``: the lanes of each level in order)."""
        has_x = bool(self.T["has_x"])
        body = []
        for f in self.order:
            for kind, refactor in (("step", True), ("resolve", False)):
                body += ["", "", "@wp.func", f"def _{kind}_up_{f}({_ARRAYS}{_OWN[kind]}, i: int):"]
                self._loads(body, f, refactor)
                self._front_up(body, f, refactor)
            body += ["", "", "@wp.func", f"def _down_front_{f}({_ARRAYS}, i: int):"]
            self.held_words = {}  # words of other fronts may come from other threads: load them
            self._down_loads(body, f, has_x)
            self._front_down(body, f, has_x)

        def level_function(name: str, params: str, level, call) -> None:
            body.extend(["", "", "@wp.func", f"def {name}({params}, i: int, j: int):"])
            for slot, f in enumerate(level):
                body.extend([f"    {'if' if slot == 0 else 'elif'} j == {slot}:", f"        {call(f)}"])

        downs = []  # the downward levels, parents first: one function each, shared by both kernels
        for d, level in enumerate(reversed(levels)):
            downs.append((f"_down_level_{d}", "work, X, S"))
            level_function(downs[-1][0], _ARRAYS, level, lambda f: f"_down_front_{f}(work, X, S, i)")
        phases = {}
        for kind in ("step", "resolve"):
            ups = []
            for u, level in enumerate(levels):
                ups.append((f"_{kind}_up_level_{u}", _PASS[kind]))
                level_function(ups[-1][0], f"{_ARRAYS}{_OWN[kind]}", level,
                               lambda f, kind=kind: f"_{kind}_up_{f}({_PASS[kind]}, i)")
            phases[kind] = ups + downs
        for kind in ("step", "resolve"):
            body += ["", "", f"@wp.kernel(launch_bounds={block})  # at most 65536 / {block} registers per thread",
                     f"def {kind}_kernel({_ARRAYS}{_OWN[kind]}):",
                     f'    """Instance blocks (CUDA: dim = blocks x {block}, block_dim {block}): {kind}, a barrier after each level."""',
                     f"    i, j = lane_work(wp.tid(), {k}, {block}, work.shape[0])"]
            for name, args in phases[kind]:
                body += [f"    {name}({args}, i, j)", "    block_barrier()"]
            body += ["", "", "@wp.kernel", f"def {kind}_kernel_sequential({_ARRAYS}{_OWN[kind]}):",
                     f'    """{kind}_kernel on the CPU (dim = blocks): the lanes of each level in order."""',
                     "    b = wp.tid()"]
            for name, args in phases[kind]:
                body += [f"    for lane in range({block}):", f"        i, j = lane_work(b * {block} + lane, {k}, {block}, work.shape[0])",
                         f"        {name}({args}, i, j)"]
        head = self._head(block_dim=block, imports=["from newton_branch.codegen.lanes import block_barrier, lane_work"])
        return "\n".join(head + body) + "\n"

    def _head(self, block_dim: int = FRONT_BLOCK_DIM, imports: list[str] = ()) -> list[str]:
        """Imports, module options, the register types and the helpers the body (emitted first) uses."""
        sizes = set()
        for ne, ns in self.classes:
            sizes |= {ne, ne + ns} | ({ns} if ns else set())
        sizes |= self.vector_sizes
        head = ["import warp as wp", *imports, "", "# forward only (no adjoint code); loops stay loops with literal bounds, for the C++/CUDA compiler to unroll",
                f"wp.set_module_options({{\"enable_backward\": False, \"max_unroll\": 1, \"block_dim\": {block_dim}}})", ""]
        for n in sorted(sizes):
            head.append(f"_M{n} = wp.types.matrix(shape=({n}, {n}), dtype=wp.float32)")
            head.append(f"_V{n} = wp.types.vector(length={n}, dtype=wp.float32)")
        for d in sorted(self.s_widths - {6}):
            head.append(f"_E{d} = wp.types.matrix(shape=(6, {d}), dtype=wp.float32)")
        head.append('''

@wp.func
def _s_cols(S: wp.array3d(dtype=wp.spatial_vector), i: int, fr: int, dof: int, d: int) -> wp.spatial_matrix:
    """S_b as a 6x6 matrix (d columns, zero padded)."""
    F = wp.spatial_matrix()
    for j in range(d):
        col = S[i, fr, dof + j]
        for r in range(6):
            F[r, j] = col[r]
    return F
''')
        for d in sorted(self.s_widths):
            t = "wp.spatial_matrix" if d == 6 else f"_E{d}"
            head.append(f'''

@wp.func
def _s{d}(S: wp.array3d(dtype=wp.spatial_vector), i: int, fr: int, dof: int) -> {t}:
    """S_b of a {d}-dof joint, 6 x {d}."""
    F = {t}()
    for j in range({d}):
        col = S[i, fr, dof + j]
        for r in range(6):
            F[r, j] = col[r]
    return F
''')
        for ne, ns in self.classes:
            head.extend(_class_funcs(ne, ns))
        return head


def serial_module(host_tables: dict, order, provenance):
    """Generate, write and import the plan-specialised serial module; returns its ``GeneratedFile``.

    Args:
        host_tables: The plan's tables from ``codegen.tables.build_tables`` (numpy int32 arrays).
        order: Front indices in the schedule's (upward) order.
        provenance: The plan and schedule it is made for (``writer.Provenance``).
    """
    text = _Emitter(host_tables, order).text()
    return write_module(dataclasses.replace(provenance, generator=__name__, kind="serial"), text)


def lanes_module(host_tables: dict, levels, k: int, block: int, provenance):
    """Generate, write and import the plan-specialised instance-blocks module; returns its ``GeneratedFile``.

    Args:
        host_tables: The plan's tables from ``codegen.tables.build_tables`` (numpy int32 arrays).
        levels: Front indices per level, leaves first (``Schedule.instance_blocks``' launches).
        k: Instances per block.
        block: Threads per block, ``k x`` the widest level.
        provenance: The plan and schedule it is made for.
    """
    order = [f for level in levels for f in level]
    text = _Emitter(host_tables, order, messages_in_registers=False).lanes_text(levels, k, block)
    return write_module(dataclasses.replace(provenance, generator=__name__, kind="instance_blocks"), text)
