"""BLOCK workers (``Schedule.cooperative``, ``Schedule.fused``): front operators on shared-memory tiles.

A block of threads per (instance, group) runs each front's dense operators with Warp's tile
primitives. The front's ``D | G | C`` segments (contiguous in the workspace) and its right-hand side
``[h; c]`` are loaded as tiles, viewed as ``D`` (``n_e x n_e``), ``G`` (``n_e x n_s``), ``C``
(``n_s x n_s``), ``y`` and ``m``, and factored in place (eqs. 4-5): ``tile_cholesky_inplace(D)``,
``tile_lower_solve_inplace(D, G)`` (``Z``), ``tile_matmul(Z^T, Z, C, alpha=-1)`` (``M_f``), then
``y = L^-1 h`` and ``m = c - Z^T y``; the pivot flag is set from ``L``'s diagonal. Assembly (eq. 3)
runs before, in a THREAD gather launch per launch (``fronts.gather_kernel``), and the downward sweep
after, in the THREAD ``fronts.down_kernel`` per launch (``O(n^2)`` per front against the factor's
``O(n^3)``). A sweep of several right-hand-side columns (``br.compile(rhs_tile=)``, ``fronts.Columns``)
loads each column's ``[h; c]`` in turn against the ``L`` and ``Z`` held in shared memory.

A class whose plain tile factor exceeds the shared-memory budget per block runs as a *split factor*
(``schedule.tile_layout``): one callee loads ``D | G`` and ``[h; c]`` and produces ``L``, ``Z``,
``y`` and ``m``; then one callee per contiguous row block of ``C`` loads ``Z`` and those rows and
applies ``C <- C - Z^T Z``. Warp allocates a function's shared tiles as a stack frame on top of its
caller's, so a kernel whose only tiles live in callees needs only its widest step.

``Schedule.fused`` walks a chain of fronts in one block: before each link, a block barrier (the
previous link's stores are visible and its shared tiles free), lane 0 adds the in-chain message (the
previous link's ``M_f``, ``m_f``; skipped by the gather) through the table recipe, a barrier, then the
link's tile factor, dispatched on its class (uniform over the block). One kernel serves every chain,
so each class operator is emitted once (a kernel per chain shape would repeat them, and its compile).

Generated text, one module per solver: the table-driven variant reads fronts and offsets from the
schedule's group tables (its text depends only on the classes and their layouts, so plans with the
same classes share it); ``specialize=True`` emits one kernel per (launch, key) with every front,
offset, class and in-chain message as literal vectors, still one call site per class.
"""

from __future__ import annotations

from ..schedule import TileLayout
import dataclasses

from .writer import write_module

# module options of every BLOCK module: forward only; Warp's cooperative tile solvers and scalar GEMM
# (libmathdx's cuSolverDx/cuBLASDx would add LTO compiles of tens of seconds per class)
_OPTIONS = '{"enable_backward": False, "enable_mathdx_solver": False, "enable_mathdx_gemm": False, "block_dim": %d}'
_TILE_ARGS = ("work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), i: int, f: int, d0: int, r0: int, "
              "refactor: int, cols: Columns")
_LINK_ARGS = ("t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix), "
              "S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32)")
_LINK_PASS = "t, work, X, S, inject, rhs_in"
# a fused kernel's arguments: the link's, then the pivot flags
_CHAIN_ARGS = _LINK_ARGS + ", flags: wp.array2d(dtype=wp.int32)"


def _view(tile: str, offset: int, words: int, shape: tuple[int, int]) -> str:
    """A 2D view of words ``offset .. offset + words`` of a 1D shared tile (no storage of its own)."""
    return f"wp.tile_reshape(wp.tile_view({tile}, offset=({offset},), shape=({words},)), shape={shape})"


def _class_text(lay: TileLayout) -> str:
    """The tile operator ``_tile_up_{n_e}_{n_s}`` of one class (plain or split, see the module doc)."""
    ne, ns = lay.n_e, lay.n_s
    n, c = ne + ns, f"{ne}_{ns}"
    dg = ne * ne + ne * ns
    views = [f"    D = {_view('F', 0, ne * ne, (ne, ne))}"]
    if ns:
        views.append(f"    G = {_view('F', ne * ne, ne * ns, (ne, ns))}")
        if not lay.split:
            views.append(f"    C = {_view('F', dg, ns * ns, (ns, ns))}")
    factor = ["        wp.tile_cholesky_inplace(D)"]
    if ns:
        factor.append("        wp.tile_lower_solve_inplace(D, G)  # Z = L^-1 G")
        if not lay.split:
            factor.append("        wp.tile_matmul(wp.tile_transpose(G), G, C, alpha=-1.0)  # M_f = C - Z^T Z")
    factor += ["        bad = int(0)", f"        for r in range({ne}):", "            if not (wp.tile_extract(D, r, r) > 0.0):",
               "                bad = 1", "        flags[i, f] = bad", "        wp.tile_store(row, F, offset=d0)"]
    # each column's right-hand side through the factors held in shared memory (rhs_tile columns per sweep)
    up = ["    for c in range(cols.n):",
          "        block_barrier()  # the previous column's store has read its tile",
          f"        h = wp.tile_load(row, shape={n}, offset=r0 + cols.dr[c], storage=\"shared\")",
          f"        y = {_view('h', 0, ne, (ne, 1))}",
          "        wp.tile_lower_solve_inplace(D, y)  # y = L^-1 h"]
    if ns:
        up += [f"        m = {_view('h', ne, ns, (ns, 1))}",
               "        wp.tile_matmul(wp.tile_transpose(G), y, m, alpha=-1.0)  # m_f = c - Z^T y"]
    up.append("        wp.tile_store(row, h, offset=r0 + cols.dr[c])")
    name = f"_tile_factor_{c}" if lay.split else f"_tile_up_{c}"
    what = "L, Z, y and m (split: the Schur update follows)" if lay.split else "L | Z | M_f and y | m_f in place"
    out = [f'''

@wp.func
def {name}({_TILE_ARGS}):
    """Class ({ne}; {ns}) on tiles: {what} (refactor: else only the sweep on the stored L, Z)."""
    row = work[i]
    F = wp.tile_load(row, shape={dg if lay.split else dg + ns * ns}, offset=d0, storage="shared")''', *views, "    if refactor != 0:", *factor, *up]
    if not lay.split:
        return "\n".join(out) + "\n"
    calls = []
    for r, rows in lay.row_blocks:
        out.append(f'''

@wp.func
def _tile_schur_{c}_{r}(work: wp.array2d(dtype=wp.float32), i: int, d0: int):
    """Rows {r} .. {r + rows} of C <- C - Z^T Z (class ({ne}; {ns}), split factor)."""
    row = work[i]
    Zt = wp.tile_load(row, shape={ne * ns}, offset=d0 + {ne * ne}, storage="shared")
    Ct = wp.tile_load(row, shape={rows * ns}, offset=d0 + {dg + r * ns}, storage="shared")
    Z = {_view('Zt', 0, ne * ns, (ne, ns))}
    Cr = {_view('Ct', 0, rows * ns, (rows, ns))}
    wp.tile_matmul(wp.tile_transpose(wp.tile_view(Z, offset=(0, {r}), shape=({ne}, {rows}))), Z, Cr, alpha=-1.0)
    wp.tile_store(row, Ct, offset=d0 + {dg + r * ns})''')
        calls += ["        block_barrier()  # the previous step's stores are visible, its tiles free",
                  f"        _tile_schur_{c}_{r}(work, i, d0)"]
    out.append(f'''

@wp.func
def _tile_up_{c}({_TILE_ARGS}):
    """Class ({ne}; {ns}) as a split factor: every step a callee, so the block needs only the widest."""
    _tile_factor_{c}(work, flags, i, f, d0, r0, refactor, cols)
    if refactor != 0:''')
    out += calls
    return "\n".join(out) + "\n"


_LINK = f'''

@wp.func
def _link({_LINK_ARGS}, i: int, f: int, s: int, lane: int, refactor: int, cols: Columns):
    """Before a chain link: the previous link's stores are visible, then lane 0 adds the in-chain message
    ``s`` (``-1``: none) to front ``f`` (every column's right-hand side); the tile factor reads it after
    the second barrier."""
    block_barrier()
    if s >= 0 and lane == 0:
        if refactor != 0:
            _add_source_matrix(t, work, X, S, i, f, s)
        for c in range(cols.n):
            _add_source_rhs(t, work, X, S, inject, rhs_in, i, f, s, cols.dr[c], (cols.first + c) * cols.width)
    block_barrier()
'''


def kernel_name(key, launch: int | None = None) -> str:
    """The tile kernel of a key (``Schedule.tile_keys``); with ``launch``, the plan-specialised one."""
    base = "chains" if key == "chains" else f"up_{key[0]}_{key[1]}"
    return base if launch is None else f"{base}_launch{launch}"


def block_text(schedule, layouts: dict, host_tables: dict | None = None, chain_src=None) -> str:
    """The BLOCK module of ``schedule``: the class operators and a tile kernel per key (table-driven),
    or per (launch, key) when ``host_tables`` (``codegen.tables.build_tables``) are given: the
    plan-specialised variant, its fronts, offsets and (fused) in-chain messages ``chain_src`` (per
    front, the table source of its in-chain message or -1) as literal vectors, one call site per class."""
    fused = schedule.kind == "fused"
    shapes = sorted(layouts)
    body = [_class_text(layouts[shape]) for shape in shapes]
    if fused:
        body.append(_LINK)
    if host_tables is None:
        for key in sorted(set(schedule.tile_keys), key=str):
            body.append(_table_kernel(key, shapes))
    else:
        T = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in host_tables.items()}
        for li, launch in enumerate(schedule.launches):
            for key, first, count in schedule.tile_runs(launch):
                groups = [schedule.groups[g] for g in range(first, first + count)]
                body.append(_special_kernel(key, li, groups, T, chain_src, shapes))
    head = ["import warp as wp", "", "from newton_branch.codegen.fronts import Columns, FrontTables, _add_source_matrix, _add_source_rhs",
            "from newton_branch.codegen.lanes import block_barrier", "",
            f"wp.set_module_options({_OPTIONS % schedule.threads})"]
    return "\n".join(head + body) + "\n"


def _dispatch(shapes, cls: str, ind: str) -> list[str]:
    """Run the link's class operator (``cls``: its index in ``shapes``; block-uniform, no divergence)."""
    if len(shapes) == 1:
        return [f"{ind}_tile_up_{shapes[0][0]}_{shapes[0][1]}(work, flags, i, f, d0, r0, refactor, cols)"]
    lines = []
    for k, (ne, ns) in enumerate(shapes):
        lines += [f"{ind}{'if' if k == 0 else 'elif'} {cls} == {k}:", f"{ind}    _tile_up_{ne}_{ns}(work, flags, i, f, d0, r0, refactor, cols)"]
    return lines


def _table_kernel(key, shapes) -> str:
    name = kernel_name(key)
    if key != "chains":
        ne, ns = key
        return f'''

@wp.kernel
def {name}(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32),
        group_fronts: wp.array(dtype=wp.int32), first: int, refactor: int, cols: Columns):
    """Cooperative schedule, class ({ne}; {ns}): dim (B, fronts), a block per (instance, front)."""
    i, j = wp.tid()
    f = group_fronts[first + j]
    _tile_up_{ne}_{ns}(work, flags, i, f, t.front_d[f], t.front_rhs[f], refactor, cols)
'''
    lines = [f'''

@wp.kernel
def {name}({_CHAIN_ARGS}, chain_src: wp.array(dtype=wp.int32), front_class: wp.array(dtype=wp.int32),
        group_start: wp.array(dtype=wp.int32), group_fronts: wp.array(dtype=wp.int32), first: int, refactor: int,
        cols: Columns):
    """Fused schedule: dim (B, chains), a block per (instance, chain) walks its links, children first."""
    i, j, lane = wp.tid()
    g = first + j
    for k in range(group_start[g], group_start[g + 1]):
        f = group_fronts[k]
        _link({_LINK_PASS}, i, f, chain_src[f], lane, refactor, cols)
        d0 = t.front_d[f]
        r0 = t.front_rhs[f]''']
    lines += _dispatch(shapes, "front_class[f]", "        ")
    return "\n".join(lines) + "\n"


def _literal(name: str, values) -> str:
    """A module constant: an int32 vector of ``values`` (indexed at run time in the kernels)."""
    return f"{name} = wp.constant(wp.types.vector(length={len(values)}, dtype=wp.int32)({', '.join(str(v) for v in values)}))"


def _special_kernel(key, launch: int, groups, T: dict, chain_src, shapes) -> str:
    name = kernel_name(key, launch)
    if key != "chains":
        fronts = [g[0] for g in groups]
        tag = f"_L{launch}_{key[0]}_{key[1]}"
        lines = ["", "", _literal(f"{tag}_F", fronts), _literal(f"{tag}_D", [T["front_d"][f] for f in fronts]),
                 _literal(f"{tag}_R", [T["front_rhs"][f] for f in fronts]), "", "",
                 "@wp.kernel", f"def {name}(work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), refactor: int, cols: Columns):",
                 f'    """Cooperative schedule, launch {launch}, class {key}: dim (B, {len(fronts)}), this plan only."""',
                 "    i, j = wp.tid()",
                 f"    fs, ds, rs = {tag}_F, {tag}_D, {tag}_R",
                 f"    _tile_up_{key[0]}_{key[1]}(work, flags, i, fs[j], ds[j], rs[j], refactor, cols)"]
        return "\n".join(lines) + "\n"
    links = [f for chain in groups for f in chain]
    starts = [0]
    for chain in groups:
        starts.append(starts[-1] + len(chain))
    cls = {shape: k for k, shape in enumerate(shapes)}
    tag = f"_L{launch}"
    lines = ["", "", _literal(f"{tag}_START", starts), _literal(f"{tag}_F", links),
             _literal(f"{tag}_D", [T["front_d"][f] for f in links]), _literal(f"{tag}_R", [T["front_rhs"][f] for f in links]),
             _literal(f"{tag}_M", [chain_src[f] for f in links]),
             _literal(f"{tag}_C", [cls[(T["front_ne"][f], T["front_ns"][f])] for f in links]), "", "",
             "@wp.kernel", f"def {name}({_CHAIN_ARGS}, refactor: int, cols: Columns):",
             f'    """Fused schedule, launch {launch}: dim (B, {len(groups)}), a block per (instance, chain), this plan only."""',
             "    i, j, lane = wp.tid()",
             f"    starts, fs, ds, rs, ms, cs = {tag}_START, {tag}_F, {tag}_D, {tag}_R, {tag}_M, {tag}_C",
             "    for k in range(starts[j], starts[j + 1]):",
             "        f = fs[k]",
             f"        _link({_LINK_PASS}, i, f, ms[k], lane, refactor, cols)",
             "        d0 = ds[k]",
             "        r0 = rs[k]"]
    lines += _dispatch(shapes, "cs[k]", "        ")
    return "\n".join(lines) + "\n"


def block_module(schedule, layouts: dict, provenance, host_tables: dict | None = None, chain_src=None):
    """Generate, write and import the BLOCK module (see ``block_text``); returns its ``GeneratedFile``."""
    text = block_text(schedule, layouts, host_tables, chain_src)
    return write_module(dataclasses.replace(provenance, generator=__name__, kind=schedule.kind), text)
