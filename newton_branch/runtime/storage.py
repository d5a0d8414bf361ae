"""Device storage helpers shared by the solver's parts: instance-minor arrays, index tables, memory."""

from __future__ import annotations

import os

import numpy as np
import warp as wp


def instance_minor(shape: tuple[int, int], dtype, device):
    """A zeroed ``(B, n)`` array indexed ``[instance, word]`` but stored word-major (``n x B``), so
    that the threads of neighbouring instances touch neighbouring addresses (coalesced on CUDA)."""
    B, n = shape
    storage = wp.zeros((max(n, 1), B), dtype=dtype, device=device)
    size = wp.types.type_size_in_bytes(dtype)
    view = wp.array(ptr=storage.ptr, dtype=dtype, shape=(B, n), strides=(size, size * B), device=device)
    view._ref = storage  # the view owns no memory: keep the storage alive with it
    return view


def ints(values, device):
    """An int32 ``wp.array`` of ``values`` (one 0 for an empty list: Warp arrays are never empty here)."""
    return wp.array(np.asarray(values if len(values) else [0], np.int32), dtype=wp.int32, device=device)


def free_memory(device):
    """Free bytes on a CUDA device; physical memory for the CPU (``None`` where unknown)."""
    if device.is_cuda:
        return device.free_memory
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def scalar_count(value) -> int:
    """Float32 scalars in an array (a ``wp.array`` of vectors or matrices counts their components)."""
    if hasattr(value, "ptr") and hasattr(value, "dtype"):
        return int(value.size) * wp.types.type_size(value.dtype)
    return int(np.asarray(value).size)


def same_layout(array, dtype):
    """``array`` viewed as ``dtype`` where both are vector types of one length and scalar (e.g. Newton's
    ``vec4`` quaternion targets for a ``wp.quat`` argument), by reference; else ``array`` itself."""
    a, b = array.dtype, dtype
    shapes = [getattr(t, "_shape_", None) for t in (a, b)]
    if a is b or shapes[0] is None or len(shapes[0]) != 1 or shapes[0] != shapes[1]:
        return array
    if a._wp_scalar_type_ is not b._wp_scalar_type_ or not array.is_contiguous:
        return array
    view = wp.array(ptr=array.ptr, dtype=b, shape=array.shape, device=array.device)
    view._ref = array  # keep the owner alive
    return view
