"""The tuning cache: measured winners per (problem structure, rows, frames, device, versions).

A JSON file (default ``~/.cache/newton_branch/tuning.json``; ``NEWTON_BRANCH_TUNING`` or a path argument
overrides it) written by ``newton-branch tune`` and read by ``"auto"``::

    {"format": "newton-branch tuning cache", "version": 1,
     "entries": [{"key": {"structure": <hash>, "rows": 68, "frames": null, "device_name": "...", "driver": "...",
                  "versions": {...}}, "robot": "ur10", "winner": "tree/serial+specialize", "winner_ms": 1.2, ...}]}

``structure`` is ``SymbolicProblem.structure_hash(instances=False)`` (one problem, whatever the batch). An
entry applies only where the structure, the frames, the device name, the driver and the versions of
newton-branch, Warp and Newton all match; among those the nearest cell in ``log(rows)`` wins. A file that is
not valid JSON, not of this format or version, or malformed is ignored with a ``TuningCacheWarning``, never
trusted; writing replaces the file atomically.
"""

from __future__ import annotations

import datetime
import functools
import json
import math
import os
import platform
import tempfile
import warnings
from pathlib import Path

FORMAT = "newton-branch tuning cache"
VERSION = 1
ENV = "NEWTON_BRANCH_TUNING"
KEY_FIELDS = ("structure", "rows", "frames", "device_name", "driver", "versions")


class TuningCacheWarning(UserWarning):
    """A tuning cache file was ignored (unreadable, foreign or malformed)."""


def default_path() -> Path:
    """``$NEWTON_BRANCH_TUNING``, else ``~/.cache/newton_branch/tuning.json``."""
    env = os.environ.get(ENV)
    return Path(env).expanduser() if env else Path.home() / ".cache" / "newton_branch" / "tuning.json"


@functools.cache
def _stack_versions() -> tuple:
    import importlib.metadata

    from newton_branch.version import __version__

    out = [("newton_branch", __version__)]
    for key, dist in (("warp", "warp-lang"), ("newton", "newton")):
        try:
            out.append((key, importlib.metadata.version(dist)))
        except importlib.metadata.PackageNotFoundError:
            out.append((key, None))
    return tuple(out)


def stack_versions() -> dict:
    """Versions an entry is valid for: newton-branch, Warp, Newton (read once per process)."""
    return dict(_stack_versions())


@functools.cache
def _cpu_description() -> str:
    # platform.processor() may run `uname -p`: once per process, not once per solver
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores"


def device_identity(device) -> dict:
    """``{"device_name", "driver"}`` of a Warp device: the GPU's name and the CUDA driver version, or
    for the CPU its processor description and core count (CPU timings differ by machine)."""
    import warp as wp

    d = wp.get_device(device)
    if d.is_cuda:
        v = wp.get_cuda_driver_version()  # (major, minor), or None where no driver is initialized
        driver = ".".join(str(x) for x in v) if isinstance(v, tuple) else str(v)
        return {"device_name": d.name, "driver": f"CUDA driver {driver}"}
    return {"device_name": "cpu", "driver": _cpu_description()}


def cell_key(structure: str, rows: int, frames: int | None, device) -> dict:
    """The cache key of one cell on ``device`` with the running stack's versions."""
    return {"structure": structure, "rows": int(rows), "frames": frames, **device_identity(device), "versions": stack_versions()}


def _valid_entry(e) -> bool:
    if not isinstance(e, dict) or not isinstance(e.get("key"), dict) or not isinstance(e.get("winner"), str):
        return False
    k = e["key"]
    return (all(f in k for f in KEY_FIELDS) and isinstance(k["structure"], str) and isinstance(k["rows"], int) and k["rows"] >= 1
            and isinstance(k["versions"], dict))


class TuningCache:
    """The entries of one tuning cache file (see the module docstring).

    Attributes:
        path: The file (may not exist yet).
        entries: Its entries, validated.
        ignored: Why the file was ignored, or ``None``.
    """

    def __init__(self, path: str | os.PathLike | None = None):
        self.path = Path(path).expanduser() if path is not None else default_path()
        self.entries: list[dict] = []
        self.ignored: str | None = None
        if self.path.is_file():
            self.entries = self._read(self.path)

    def _read(self, path: Path) -> list[dict]:
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return self._ignore(path, f"not readable as JSON ({exc})")
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            return self._ignore(path, f"not a {FORMAT} (format {data.get('format') if isinstance(data, dict) else type(data).__name__!r})")
        if data.get("version") != VERSION:
            return self._ignore(path, f"version {data.get('version')!r}; this newton-branch reads version {VERSION}")
        entries = data.get("entries")
        if not isinstance(entries, list) or not all(_valid_entry(e) for e in entries):
            return self._ignore(path, "malformed entries (each needs a key with " + ", ".join(KEY_FIELDS) + " and a winner)")
        return entries

    def _ignore(self, path: Path, why: str) -> list[dict]:
        self.ignored = why
        warnings.warn(f"tuning cache {path} ignored: {why}; run 'newton-branch tune' to rebuild it", TuningCacheWarning, stacklevel=3)
        return []

    def matching(self, key: dict) -> list[dict]:
        """Entries whose key equals ``key`` in everything but ``rows``."""
        fields = [f for f in KEY_FIELDS if f != "rows"]
        return [e for e in self.entries if all(e["key"].get(f) == key.get(f) for f in fields)]

    def lookup(self, key: dict) -> dict | None:
        """The entry for ``key``'s cell, else the nearest tuned cell of the same structure, frames,
        device and versions in ``log(rows)`` (ties: the larger), else ``None``."""
        found = self.matching(key)
        if not found:
            return None
        r = math.log(key["rows"])
        return min(found, key=lambda e: (abs(math.log(e["key"]["rows"]) - r), -e["key"]["rows"]))

    def record(self, entry: dict) -> None:
        """Add ``entry`` (replacing the one of the same key)."""
        if not _valid_entry(entry):
            raise ValueError("tuning cache entry needs a key with " + ", ".join(KEY_FIELDS) + " and a winner")
        entry = {**entry, "date": entry.get("date") or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}
        self.entries = [e for e in self.entries if e["key"] != entry["key"]] + [entry]

    def save(self, path: str | os.PathLike | None = None, entries: list[dict] | None = None) -> Path:
        """Write the entries (or ``entries``) to ``path`` (default: ``self.path``), atomically."""
        path = Path(path).expanduser() if path is not None else self.path
        path.parent.mkdir(parents=True, exist_ok=True)
        data = {"format": FORMAT, "version": VERSION, "entries": self.entries if entries is None else entries}
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
            f.write("\n")
        os.replace(tmp, path)
        return path

    def export(self, path: str | os.PathLike, *, robot: str | None = None, device_name: str | None = None) -> int:
        """Write the entries of ``robot`` and ``device_name`` (each: every one when ``None``) to
        ``path`` as a cache file of their own (a file per robot and card); returns how many."""
        chosen = [e for e in self.entries if (robot is None or e.get("robot") == robot)
                  and (device_name is None or e["key"].get("device_name") == device_name)]
        self.save(path, chosen)
        return len(chosen)

    def merge_file(self, path: str | os.PathLike) -> int:
        """Add the entries of another cache file (validated like this one; a file that is ignored adds
        nothing); returns how many were added. Call ``save`` to keep them."""
        p = Path(path).expanduser()
        if not p.is_file():
            raise ValueError(f"tuning cache {p}: no such file")
        other = TuningCache(p)
        for e in other.entries:
            self.record(e)
        return len(other.entries)
