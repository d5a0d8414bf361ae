"""Warp devices named by the caller, checked at the boundary: a name this machine lacks is refused with the
devices it has, before anything is loaded onto it (Warp's own ``Invalid device identifier: cuda:0`` names
neither the option nor the alternatives, and reaches users through whatever tried to allocate first)."""

from __future__ import annotations

import warp as wp


def available() -> list[str]:
    """The names of this machine's Warp devices (``"cpu"``, ``"cuda:0"``, ...)."""
    return [str(d) for d in wp.get_devices()]


def check_device(device, what: str = "device"):
    """The Warp device ``device`` names (``None``: Warp's default device; a ``wp.Device`` as is).

    Raises:
        ValueError: ``"<what> 'NAME': no such Warp device on this machine; available: cpu ..."``, saying
            when no CUDA device was found at all (no GPU, or no NVIDIA driver).
    """
    if device is None or isinstance(device, wp.Device):
        return wp.get_device(device)
    name = str(device)
    names = available()
    if name in names or (name == "cuda" and wp.is_cuda_available()):
        return wp.get_device(name)
    cuda = "" if wp.is_cuda_available() else " (no CUDA device was found: no GPU, or no NVIDIA driver)"
    raise ValueError(f"{what} {name!r}: no such Warp device on this machine; available: {', '.join(names)}{cuda}")
