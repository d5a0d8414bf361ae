"""Loading a solver's Warp modules at compile time, timed: compiled cold, or read from Warp's kernel cache.

Loading every module in ``br.compile`` keeps compilation out of the first launch and out of graph
capture, and lets the solver report what its setup cost (paper Table III). Inside ``deferred()``,
``br.compile`` builds a solver without loading anything: ``missing`` then says which of its modules Warp's
kernel cache lacks (asked without compiling), and ``finish`` loads them (``runtime.background``).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import time

import warp as wp

_DEFERRED = contextvars.ContextVar("newton_branch_deferred_loads", default=False)


def is_cached(module, device, block_dim) -> bool:
    """Whether ``module``'s binary for ``device`` at ``block_dim`` (``None``: the module's own option, as
    ``Module.load`` resolves it) is already loaded or complete in Warp's kernel cache: its binary and its
    metadata, the two files ``Module.load`` needs (Warp moves each into the cache whole, after compiling
    into a folder of its own, so a compile cut short leaves neither)."""
    if block_dim is None:
        block_dim = module.options["block_dim"]
    if module.execs.get((device.context, block_dim)) is not None:
        return True
    try:
        ident = module.get_module_identifier(block_dim)
        name = module._get_compile_output_name(device, block_dim=block_dim)
        meta = module._get_meta_name(block_dim=block_dim)
    except Exception:  # noqa: BLE001 - a private Warp API; without it, report the load as cold
        return False
    folder = os.path.join(wp.config.kernel_cache_dir, ident)
    return os.path.exists(os.path.join(folder, name)) and os.path.exists(os.path.join(folder, meta))


@contextlib.contextmanager
def deferred():
    """Inside the block ``load`` loads nothing (and returns no records): a solver compiled there has
    every table and kernel object but no module loaded (``finish`` loads them)."""
    token = _DEFERRED.set(True)
    try:
        yield
    finally:
        _DEFERRED.reset(token)


def load(kernels, device, block_dim_of) -> list[dict]:
    """Load the module of every kernel once, at the block size ``block_dim_of(module)`` it is launched
    at (``None``: the module's own option). Returns one record per module: ``module`` (name),
    ``seconds``, ``compiled`` (``True``: compiled cold; ``False``: found loaded or in the kernel cache)."""
    if _DEFERRED.get():
        return []
    records = []
    for module, block_dim in unique_modules(kernels, block_dim_of):
        before = is_cached(module, device, block_dim)
        t0 = time.perf_counter()
        module.load(device, block_dim=block_dim)
        records.append({"module": module.name, "seconds": time.perf_counter() - t0, "compiled": not before})
    return records


def unique_modules(kernels, block_dim_of) -> list[tuple]:
    """``(module, block_dim)`` of each distinct module of ``kernels``, in order of first appearance."""
    out, seen = [], set()
    for kernel in kernels:
        module = kernel.module
        if id(module) not in seen:
            seen.add(id(module))
            out.append((module, block_dim_of(module)))
    return out


def solver_modules(solver) -> list[tuple]:
    """``(module, block_dim)`` of every module a compiled ``br.Solver`` launches on its device."""
    return unique_modules(solver.kernels(), solver.driver.block_dim_of)


def missing(solver) -> list[tuple]:
    """The ``solver_modules`` neither loaded nor in Warp's kernel cache (``is_cached``): what loading would compile."""
    return [(m, bd) for m, bd in solver_modules(solver) if not is_cached(m, solver.device, bd)]


def finish(solver) -> list[dict]:
    """Load the modules of a solver compiled inside ``deferred()``, recording them on it as ``br.compile``
    does (``module_loads``, ``load_seconds``; ``compile_seconds`` grows by the load)."""
    t0 = time.perf_counter()
    solver.module_loads = load(solver.kernels(), solver.device, solver.driver.block_dim_of)
    solver.load_seconds = sum(m["seconds"] for m in solver.module_loads)
    solver.compile_seconds += time.perf_counter() - t0
    return solver.module_loads


def shared_bytes(kernel, device, block_dim) -> int | None:
    """Shared memory per block of a loaded kernel as Warp's code generator counted it (module metadata);
    ``None`` where Warp's private metadata is missing."""
    try:
        from warp._src.codegen import cuda_kernel_forward_name

        module_exec = kernel.module.execs[(device.context, block_dim or kernel.module.options["block_dim"])]
        return int(module_exec.meta[cuda_kernel_forward_name(kernel) + "_smem_bytes"])
    except Exception:  # noqa: BLE001 - a private Warp API; the estimate stays in shared_memory_bytes_per_block
        return None
