"""Loading a solver's Warp modules at compile time, timed: compiled cold, or read from Warp's kernel cache.

Loading every module in ``br.compile`` keeps compilation out of the first launch and out of graph
capture, and lets the solver report what its setup cost (paper Table III).
"""

from __future__ import annotations

import os
import time

import warp as wp


def is_cached(module, device, block_dim) -> bool:
    """Whether ``module``'s binary for ``device`` at ``block_dim`` (``None``: the module's own option, as
    ``Module.load`` resolves it) is already loaded or in Warp's kernel cache."""
    if block_dim is None:
        block_dim = module.options["block_dim"]
    if module.execs.get((device.context, block_dim)) is not None:
        return True
    try:
        ident = module.get_module_identifier(block_dim)
        name = module._get_compile_output_name(device, block_dim=block_dim)
    except Exception:  # noqa: BLE001 - a private Warp API; without it, report the load as cold
        return False
    return os.path.exists(os.path.join(wp.config.kernel_cache_dir, ident, name))


def load(kernels, device, block_dim_of) -> list[dict]:
    """Load the module of every kernel once, at the block size ``block_dim_of(module)`` it is launched
    at (``None``: the module's own option). Returns one record per module: ``module`` (name),
    ``seconds``, ``compiled`` (``True``: compiled cold; ``False``: found loaded or in the kernel cache)."""
    records, seen = [], set()
    for kernel in kernels:
        module = kernel.module
        if id(module) in seen:
            continue
        seen.add(id(module))
        block_dim = block_dim_of(module)
        before = is_cached(module, device, block_dim)
        t0 = time.perf_counter()
        module.load(device, block_dim=block_dim)
        records.append({"module": module.name, "seconds": time.perf_counter() - t0, "compiled": not before})
    return records


def shared_bytes(kernel, device, block_dim) -> int | None:
    """Shared memory per block of a loaded kernel as Warp's code generator counted it (module metadata);
    ``None`` where Warp's private metadata is missing."""
    try:
        from warp._src.codegen import cuda_kernel_forward_name

        module_exec = kernel.module.execs[(device.context, block_dim or kernel.module.options["block_dim"])]
        return int(module_exec.meta[cuda_kernel_forward_name(kernel) + "_smem_bytes"])
    except Exception:  # noqa: BLE001 - a private Warp API; the estimate stays in shared_memory_bytes_per_block
        return None
