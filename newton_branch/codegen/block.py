"""BLOCK workers (``Schedule.cooperative``, ``Schedule.fused``): the generated tile kernels.

A block of threads per (instance, group) runs each front's dense operators with Warp's tile primitives: the
class operators of ``codegen.tileops`` (plain or split factor per ``schedule.tile_layout``). Assembly (eq. 3)
runs before, in a THREAD gather launch (``thread.gather_kernel``), and the downward sweep after, in the THREAD
``thread.down_kernel`` (``O(n^2)`` per front against the factor's ``O(n^3)``). ``Schedule.fused`` walks a
chain of fronts in one block: before each link ``tileops.chain_link`` adds the in-chain message between two
block barriers, then the link's operator runs, dispatched on its class (uniform over the block).

Generated text, one module per solver (``writer.Writer``): the table-driven variant reads fronts and offsets
from the schedule's group tables (plans with the same classes share its module); ``specialize=True`` emits one
kernel per (launch, key) with every front, offset, class and in-chain message as literal vectors.
"""

from __future__ import annotations

import dataclasses

from .writer import Writer, write_module

# module options of every BLOCK module: forward only; Warp's cooperative tile solvers and scalar GEMM
# (libmathdx's cuSolverDx/cuBLASDx would add LTO compiles of tens of seconds per class)
_OPTIONS = '{"enable_backward": False, "enable_mathdx_solver": False, "enable_mathdx_gemm": False, "block_dim": %d}'
_LINK_ARGS = ("t: FrontTables, work: wp.array2d(dtype=wp.float32), X: wp.array3d(dtype=wp.spatial_matrix), "
              "S: wp.array3d(dtype=wp.spatial_vector), inject: wp.array(dtype=wp.int32), rhs_in: wp.array2d(dtype=wp.float32)")
_LINK_PASS = "t, work, X, S, inject, rhs_in"
# a fused kernel's arguments: the link's, then the pivot flags
_CHAIN_ARGS = _LINK_ARGS + ", flags: wp.array2d(dtype=wp.int32)"


def kernel_name(key, launch: int | None = None) -> str:
    """The tile kernel of a key (``Schedule.tile_keys``); with ``launch``, the plan-specialised one."""
    base = "chains" if key == "chains" else f"up_{key[0]}_{key[1]}"
    return base if launch is None else f"{base}_launch{launch}"


def _op(shape) -> str:
    return f"_tile_up_{shape[0]}_{shape[1]}"


def block_text(schedule, layouts: dict, host_tables: dict | None = None, chain_src=None) -> str:
    """The BLOCK module of ``schedule``: a tile kernel per key (table-driven), or per (launch, key) when
    ``host_tables`` (``codegen.tables.build_tables``) are given: the plan-specialised variant, its
    fronts, offsets and (fused) in-chain messages ``chain_src`` (per front, the table source of its
    in-chain message or -1) as literal vectors."""
    shapes = sorted(layouts)
    w = Writer()
    w("import warp as wp", "", "from newton_branch.codegen import tileops",
      "from newton_branch.codegen.fronts import Columns, FrontTables", "",
      f"wp.set_module_options({_OPTIONS % schedule.threads})", "")
    if schedule.kind == "fused":
        w("_chain_link = tileops.chain_link")
    for shape in shapes:
        lay = layouts[shape]
        rows = lay.row_blocks[0][1] if lay.split else 0
        note = f"  # split factor, Schur rows of {rows}" if lay.split else ""
        w(f"{_op(shape)} = tileops.tile_up({lay.n_e}, {lay.n_s}, {rows}){note}")
    if host_tables is None:
        for key in sorted(set(schedule.tile_keys), key=str):
            _table_kernel(w, key, shapes)
    else:
        T = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in host_tables.items()}
        for li, launch in enumerate(schedule.launches):
            for key, first, count in schedule.tile_runs(launch):
                groups = [schedule.groups[g] for g in range(first, first + count)]
                _special_kernel(w, key, li, groups, T, chain_src, shapes)
    return w.text()


def _dispatch(w: Writer, shapes, cls: str) -> None:
    """Run the link's class operator (``cls``: its index in ``shapes``; block-uniform, no divergence)."""
    call = "(work, flags, i, f, d0, r0, refactor, cols)"
    if len(shapes) == 1:
        w(_op(shapes[0]) + call)
        return
    for k, shape in enumerate(shapes):
        with w.block(f"{'if' if k == 0 else 'elif'} {cls} == {k}:"):
            w(_op(shape) + call)


def _table_kernel(w: Writer, key, shapes) -> None:
    name = kernel_name(key)
    if key != "chains":
        with w.definition("@wp.kernel", f"{name}(t: FrontTables, work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), "
                          f"group_fronts: wp.array(dtype=wp.int32), first: int, refactor: int, cols: Columns)",
                          f"Cooperative schedule, class ({key[0]}; {key[1]}): dim (B, fronts), a block per (instance, front)."):
            w("i, j = wp.tid()", "f = group_fronts[first + j]", f"{_op(key)}(work, flags, i, f, t.front_d[f], t.front_rhs[f], refactor, cols)")
        return
    with w.definition("@wp.kernel", f"{name}({_CHAIN_ARGS}, chain_src: wp.array(dtype=wp.int32), front_class: wp.array(dtype=wp.int32), "
                      f"group_start: wp.array(dtype=wp.int32), group_fronts: wp.array(dtype=wp.int32), first: int, refactor: int, "
                      f"cols: Columns)", "Fused schedule: dim (B, chains), a block per (instance, chain) walks its links, children first."):
        w("i, j, lane = wp.tid()", "g = first + j")
        with w.block("for k in range(group_start[g], group_start[g + 1]):"):
            w("f = group_fronts[k]", f"_chain_link({_LINK_PASS}, i, f, chain_src[f], lane, refactor, cols)",
              "d0 = t.front_d[f]", "r0 = t.front_rhs[f]")
            _dispatch(w, shapes, "front_class[f]")


def _literal(name: str, values) -> str:
    """A module constant: an int32 vector of ``values`` (indexed at run time in the kernels)."""
    return f"{name} = wp.constant(wp.types.vector(length={len(values)}, dtype=wp.int32)({', '.join(str(v) for v in values)}))"


def _special_kernel(w: Writer, key, launch: int, groups, T: dict, chain_src, shapes) -> None:
    name = kernel_name(key, launch)
    if key != "chains":
        fronts = [g[0] for g in groups]
        tag = f"_L{launch}_{key[0]}_{key[1]}"
        w.blank(2)
        w(_literal(f"{tag}_F", fronts), _literal(f"{tag}_D", [T["front_d"][f] for f in fronts]),
          _literal(f"{tag}_R", [T["front_rhs"][f] for f in fronts]))
        with w.definition("@wp.kernel", f"{name}(work: wp.array2d(dtype=wp.float32), flags: wp.array2d(dtype=wp.int32), refactor: int, cols: Columns)",
                          f"Cooperative schedule, launch {launch}, class {key}: dim (B, {len(fronts)}), this plan only."):
            w("i, j = wp.tid()", f"fs, ds, rs = {tag}_F, {tag}_D, {tag}_R", f"{_op(key)}(work, flags, i, fs[j], ds[j], rs[j], refactor, cols)")
        return
    links = [f for chain in groups for f in chain]
    starts = [0]
    for chain in groups:
        starts.append(starts[-1] + len(chain))
    cls = {shape: k for k, shape in enumerate(shapes)}
    tag = f"_L{launch}"
    w.blank(2)
    w(_literal(f"{tag}_START", starts), _literal(f"{tag}_F", links), _literal(f"{tag}_D", [T["front_d"][f] for f in links]),
      _literal(f"{tag}_R", [T["front_rhs"][f] for f in links]), _literal(f"{tag}_M", [chain_src[f] for f in links]),
      _literal(f"{tag}_C", [cls[(T["front_ne"][f], T["front_ns"][f])] for f in links]))
    with w.definition("@wp.kernel", f"{name}({_CHAIN_ARGS}, refactor: int, cols: Columns)",
                      f"Fused schedule, launch {launch}: dim (B, {len(groups)}), a block per (instance, chain), this plan only."):
        w("i, j, lane = wp.tid()", f"starts, fs, ds, rs, ms, cs = {tag}_START, {tag}_F, {tag}_D, {tag}_R, {tag}_M, {tag}_C")
        with w.block("for k in range(starts[j], starts[j + 1]):"):
            w("f = fs[k]", f"_chain_link({_LINK_PASS}, i, f, ms[k], lane, refactor, cols)", "d0 = ds[k]", "r0 = rs[k]")
            _dispatch(w, shapes, "cs[k]")


def block_module(schedule, layouts: dict, provenance, host_tables: dict | None = None, chain_src=None):
    """Generate, write and import the BLOCK module (see ``block_text``); returns its ``GeneratedFile``."""
    text = block_text(schedule, layouts, host_tables, chain_src)
    return write_module(dataclasses.replace(provenance, generator=__name__, kind=schedule.kind), text)
