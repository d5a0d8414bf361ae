"""Byte quantities: parse ``"512 MiB"`` and format ``41.8 KiB``."""

from __future__ import annotations

import re

FLOAT_BYTES = 4  # device arithmetic is float32: bytes per word of every workspace and plan layout

_UNITS = {"": 1, "b": 1, "kb": 10**3, "mb": 10**6, "gb": 10**9, "tb": 10**12,
          "kib": 2**10, "mib": 2**20, "gib": 2**30, "tib": 2**40}


def parse_bytes(value, what: str = "size") -> int:
    """Bytes from an int or a string such as ``"512 MiB"``, ``"2GB"``, ``"1e6"``."""
    if isinstance(value, bool):
        raise ValueError(f"{what}: expected bytes (int) or a string like '512 MiB', got {value!r}")
    if isinstance(value, (int, float)):
        if value < 0:
            raise ValueError(f"{what}: must not be negative, got {value!r}")
        return int(value)
    if isinstance(value, str):
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*", value)
        if m and m.group(2).lower() in _UNITS:
            return int(float(m.group(1)) * _UNITS[m.group(2).lower()])
    raise ValueError(f"{what}: cannot read {value!r}; use bytes (int) or a string like '512 MiB' or '2 GB'")


def format_bytes(n: float) -> str:
    """``41.8 KiB``-style text (binary units)."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{int(n)} B" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"
