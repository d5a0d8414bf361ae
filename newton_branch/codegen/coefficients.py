"""Gather the by-reference coefficients of damping, quadratic and coupling terms into their workspace slots.

Launched with dim ``(sources, B)``: consecutive threads are consecutive instances of one source,
whose words are adjacent in the instance-minor workspace. Run at every ``factor()``, so changing the caller's arrays changes the next factorization without
recompiling. Each term reads one float32 array viewed as ``(B or 1, n_values)``: a damping weight
per coordinate (or per instance), a quadratic matrix per block, a coupling matrix per pair of blocks.
"""

from __future__ import annotations

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})  # forward-only: no adjoint code to compile


@wp.kernel
def damping_kernel(work: wp.array2d(dtype=wp.float32), weight: wp.array2d(dtype=wp.float32),
                   slot: wp.array(dtype=wp.int32), width: wp.array(dtype=wp.int32), first: wp.array(dtype=wp.int32),
                   mode: int):
    """``work[i, slot[s] + j] = weight[i, c]`` with ``c`` = 0 (mode 0: one weight), ``first[s] + j``
    (mode 1: per coordinate) or ``first[s]`` (mode 2: per block); row 0 for weights shared by instances."""
    s, i = wp.tid()
    ii = i
    if weight.shape[0] == 1:
        ii = 0
    for j in range(width[s]):
        c = 0
        if mode == 1:
            c = first[s] + j
        elif mode == 2:
            c = first[s]
        work[i, slot[s] + j] = weight[ii, c]


@wp.kernel
def matrix_kernel(work: wp.array2d(dtype=wp.float32), M: wp.array2d(dtype=wp.float32),
                  slot: wp.array(dtype=wp.int32), width: wp.array(dtype=wp.int32), first: wp.array(dtype=wp.int32)):
    """``work[i, slot[s] : + w*w] = M[i, first[s] : + w*w]``."""
    s, i = wp.tid()
    ii = i
    if M.shape[0] == 1:
        ii = 0
    w = width[s]
    for j in range(w * w):
        work[i, slot[s] + j] = M[ii, first[s] + j]


@wp.kernel
def coupling_kernel(work: wp.array2d(dtype=wp.float32), C: wp.array2d(dtype=wp.float32),
                    slot: wp.array(dtype=wp.int32), wa: int, wb: int, first: wp.array(dtype=wp.int32)):
    """``work[i, slot[s] : + (wa+wb)^2] = [[0, C], [C^T, 0]]`` (row-major) with ``C = M[i, first[s] : + wa*wb]``
    (``wa x wb``, row-major): the slot of a two-entry coupling source."""
    s, i = wp.tid()
    ii = i
    if C.shape[0] == 1:
        ii = 0
    w = wa + wb
    for r in range(w):
        for c in range(w):
            v = float(0.0)
            if r < wa and c >= wa:
                v = C[ii, first[s] + r * wb + (c - wa)]
            elif r >= wa and c < wa:
                v = C[ii, first[s] + c * wb + (r - wa)]
            work[i, slot[s] + r * w + c] = v


def as_instance_rows(value, B: int, n_values: int, device, what: str):
    """A float32 ``wp.array2d`` of shape ``(B or 1, n_values)`` over ``value`` (by reference for a ``wp.array``)."""
    if hasattr(value, "ptr") and hasattr(value, "device"):
        if str(value.device) != str(wp.get_device(device)):
            raise ValueError(f"{what}: array is on {value.device}, the solver on {wp.get_device(device)}; move it with .to()")
        flat = value.flatten() if value.ndim > 1 or value.dtype != wp.float32 else value
        if flat.dtype != wp.float32:
            flat = wp.array(ptr=flat.ptr, dtype=wp.float32, shape=(flat.size * wp.types.type_size(flat.dtype),), device=flat.device)
        size = flat.shape[0]
        rows = B if size == B * n_values else 1
        if size not in (B * n_values, n_values):
            raise ValueError(f"{what}: a by-reference array must hold {n_values} values per instance (or {n_values} shared), got {size}")
        return flat.reshape((rows, n_values))
    arr = np.asarray(value, dtype=np.float32)
    if arr.size == 1:
        arr = np.broadcast_to(arr.reshape(1, 1), (1, n_values))
    elif arr.size == n_values:
        arr = arr.reshape(1, n_values)
    elif arr.size == B * n_values:
        arr = arr.reshape(B, n_values)
    else:
        raise ValueError(f"{what}: expected 1, {n_values} or {B} x {n_values} values, got shape {arr.shape}")
    return wp.array(np.ascontiguousarray(arr), dtype=wp.float32, device=device)
