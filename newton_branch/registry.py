"""Solver registry: factories by ``(kind, name)``, so scene configs pick solvers by name.

Newton has no solver registry; this one lets a scene runner write ``registry.get("ik", name)(...)`` for
any installed solver of a kind, with one call signature per kind: ``"ik"`` (``newton.ik.IKSolver``'s),
``"trajectory"`` (``TrajectoryIKDense``'s) and ``"contact"`` (``newton.solvers.SolverSteel``'s), each
then its solver-specific keywords (docs/design.md, "The registry's kinds"); an unknown keyword raises
``TypeError``.

Another installed package adds solvers through the entry-point group ``newton_branch.solvers``, each
entry named ``"<kind>:<name>"`` and pointing at the factory (``"ik:my_solver" = "my_package.ik:make_solver"``).
Entry points are read on the first ``get``/``available``; a factory is imported only when asked for. The
built-in solvers (``ik:``, ``trajectory:``, ``contact:`` ``branch`` and ``native``) are entry points of
this package's own ``pyproject.toml`` like any plug-in (so the core never imports the adapters);
``register`` at run time takes precedence over entry points.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import warnings
from collections.abc import Callable

ENTRY_POINT_GROUP = "newton_branch.solvers"

_registered: dict[tuple[str, str], Callable] = {}
_lazy: dict[tuple[str, str], object] = {}  # entry points, loaded on get
_entry_points_read = False


def register(kind: str, name: str, factory: Callable, *, replace: bool = False) -> None:
    """Register ``factory`` as solver ``name`` of ``kind``.

    Raises:
        TypeError: If ``factory`` is not callable or the names are not strings.
        ValueError: If ``kind:name`` is registered already (pass ``replace=True`` to override).
    """
    _check_name(kind, "kind")
    _check_name(name, "name")
    if not callable(factory):
        raise TypeError(f"registry.register({kind!r}, {name!r}): factory must be callable, got {type(factory).__name__}")
    key = (kind, name)
    if key in _registered and not replace:
        raise ValueError(f"registry.register: {kind}:{name} is registered already; pass replace=True to override it")
    _registered[key] = factory


def unregister(kind: str, name: str) -> None:
    """Remove a run-time registration (built-ins and entry points stay)."""
    _registered.pop((kind, name), None)


def get(kind: str, name: str) -> Callable:
    """The factory of solver ``name`` of ``kind`` (see the module docstring for its signature).

    Raises:
        ValueError: For an unknown name, listing the available ones of that kind.
    """
    _read_entry_points()
    key = (kind, name)
    if key in _registered:
        return _registered[key]
    if key in _lazy:
        return _load(key)
    names = available(kind)
    if not names:
        known = sorted({k for k, _ in (*_registered, *_lazy)})
        raise ValueError(f"no solvers of kind {kind!r}; known kinds: {', '.join(known) or 'none'}")
    raise ValueError(f"unknown {kind} solver {name!r}; available: {', '.join(names)}")


def available(kind: str) -> tuple[str, ...]:
    """Names of the solvers of ``kind``, sorted."""
    _read_entry_points()
    return tuple(sorted({n for k, n in (*_registered, *_lazy) if k == kind}))


def _load(key):
    target = _lazy[key]
    try:
        factory = target.load()
    except Exception as exc:
        raise ImportError(f"solver {key[0]}:{key[1]} could not be loaded from {target.value}: {exc}") from exc
    if not callable(factory):
        raise TypeError(f"solver {key[0]}:{key[1]} ({target.value}) is not callable")
    _registered.setdefault(key, factory)
    return _registered[key]


def _read_entry_points() -> None:
    global _entry_points_read
    if _entry_points_read:
        return
    _entry_points_read = True
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        kind, sep, name = ep.name.partition(":")
        if not sep or not kind or not name:
            warnings.warn(f"entry point {ep.name!r} ({ep.value}) in {ENTRY_POINT_GROUP!r} is not named 'kind:name'; skipped", stacklevel=3)
            continue
        key = (kind, name)
        current = _lazy.get(key)
        if current is not None and current.value.replace(" ", "") != ep.value.replace(" ", ""):
            warnings.warn(f"entry point {ep.name!r} ({ep.value}) clashes with {current.value}; kept the first", stacklevel=3)
            continue
        _lazy.setdefault(key, ep)


def _reset_for_tests() -> None:
    """Forget run-time registrations and re-read entry points on next use."""
    global _entry_points_read
    _registered.clear()
    _lazy.clear()
    _entry_points_read = False


def _check_name(value, what: str) -> None:
    if not isinstance(value, str) or not value or ":" in value:
        raise TypeError(f"registry: solver {what} must be a non-empty str without ':', got {value!r}")
