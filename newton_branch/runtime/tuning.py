"""The tuning cache: measured winners per (problem structure, rows, frames, device, versions).

A JSON file (default ``~/.cache/newton_branch/tuning.json``; ``NEWTON_BRANCH_TUNING`` or a path
argument overrides it) written by ``newton-branch tune`` and read by ``order="auto"`` /
``schedule="auto"``::

    {"format": "newton-branch tuning cache", "version": 1,
     "entries": [{"key": {"structure": <hash>, "rows": 68, "frames": null, "device_name": "...",
                          "driver": "...", "versions": {...}},
                  "robot": "ur10", "batch": 4, "starts": 17, "winner": "tree/serial+specialize",
                  "winner_ms": 1.2, "native_ms": 1.3, "candidates": [...], "date": "..."}]}

``structure`` is the problem's structure hash without its instance count (``SymbolicProblem.
structure_hash(instances=False)``): one robot with one set of objectives, whatever the batch. An entry
applies only where the structure, the frames, the device name, the driver and the versions of
newton-branch, Warp and Newton all match; among those the nearest cell in ``log(rows)`` wins. A file
that is not valid JSON, not of this format or version, or whose entries are malformed is ignored with
a ``TuningCacheWarning``, never trusted; writing replaces the file atomically.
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


AUTO = "auto"


def choose(structure: str, rows: int, dofs: int, device, *, frames: int | None = None, order: str = AUTO, schedule: str = AUTO,
           specialize: bool | None = None, block_dim: int | None = None, exclude=(), fallback=None,
           cache: TuningCache | str | os.PathLike | None = None, who: str = "auto") -> tuple:
    """Resolve ``order="auto"`` / ``schedule="auto"`` for one cell: the tuning cache's winner for the
    nearest tuned cell, else the cost model's fastest prediction, else ``fallback``; every choice
    within what the caller fixed (``order``, ``schedule``, ``specialize``, ``block_dim``: ``AUTO`` /
    ``None`` leave them free) and outside ``exclude`` (configuration names, e.g. ones too slow to
    compile on this device).

    Args:
        structure: ``SymbolicProblem.structure_hash(instances=False)`` of the problem.
        rows: Instances solved together; dofs: solved dofs (the cost model's features).
        device: The Warp device.
        fallback: A ``Configuration`` used where neither the cache nor the model speaks (the rule).
        cache: A ``TuningCache``, a cache file path, or ``None`` for the default file.

    Returns:
        ``(Configuration, info)``; ``info`` has ``source`` (``"given"``, ``"tuned"``, ``"cost model"`` or
        ``"rule"``), ``why`` (a sentence), ``configuration`` (its name), and for ``"tuned"`` the cell and
        cache file it came from.
    """
    import warp as wp

    from newton_branch.schedule import configs
    from newton_branch.schedule.costmodel import shipped

    cuda = wp.get_device(device).is_cuda
    if order != AUTO and schedule != AUTO:
        config = configs.Configuration(order, schedule, bool(specialize), block_dim)
        return config, {"source": "given", "configuration": config.name, "why": "order and schedule given"}

    def allowed(c) -> bool:
        return ((order == AUTO or c.order == order) and (schedule == AUTO or c.schedule == schedule)
                and (specialize is None or c.specialize == bool(specialize)) and (block_dim is None or c.block_dim in (None, block_dim))
                and c.name not in exclude)

    pool = [c for c in configs.candidates(cuda=cuda) if allowed(c)]
    fixed = ", ".join(f"{k}={v!r}" for k, v in (("order", order), ("schedule", schedule)) if v != AUTO)
    within = f" among the {len(pool)} candidates with {fixed}" if fixed else ""
    if not pool:
        raise ValueError(f"{who}: no configuration fits order={order!r}, schedule={schedule!r}, specialize={specialize!r}"
                         + (f" outside {', '.join(exclude)}" if exclude else ""))
    tc = cache if isinstance(cache, TuningCache) else TuningCache(cache)
    key = cell_key(structure, rows, frames, device)
    entry = tc.lookup(key)
    if entry is not None:
        timed = [(c.get("configuration"), c.get("ms")) for c in entry.get("candidates", ()) if c.get("gate_passed")]
        timed = [(entry["winner"], entry.get("winner_ms"))] + sorted((t for t in timed if isinstance(t[1], (int, float))), key=lambda t: t[1])
        for name, ms in timed:
            try:
                config = configs.parse(name)
            except ValueError:
                continue
            if not allowed(config):
                continue
            cell = entry["key"]["rows"]
            near = "this cell" if cell == rows else f"the nearest tuned cell ({cell} rows; this one has {rows})"
            what = "winner" if name == entry["winner"] else f"fastest gate-passing candidate{within}"
            at = f", {ms:.4g} ms" if isinstance(ms, (int, float)) else ""
            return config, {"source": "tuned", "configuration": config.name, "cache": str(tc.path), "tuned_rows": cell,
                            "why": f"the tuning cache's {what} for {near}{at} ({tc.path})"}
    ranked = [(c, ms) for c, ms in shipped().rank(pool, rows, dofs, cuda=cuda) if ms is not None]
    if ranked:
        config, ms = ranked[0]
        return config, {"source": "cost model", "configuration": config.name, "predicted_ms": ms,
                        "why": f"no tuned cell; the cost model's fastest of {len(ranked)} predicted configurations{within}, "
                               f"{ms:.3g} ms predicted for {rows} rows x {dofs} dofs on {'CUDA' if cuda else 'the CPU'}"}
    config = fallback if fallback is not None and allowed(fallback) else pool[0]
    return config, {"source": "rule", "configuration": config.name,
                    "why": f"no tuned cell and no cost-model prediction{within}; the default rule"}
