"""Solver registry: factories by ``(kind, name)``, so scene configs pick solvers by name.

Newton has no solver registry; this one lets a scene runner write ``registry.get("ik", name)(...)``
for any installed solver of a kind, with one call signature per kind.

Kinds and their factory signatures
----------------------------------
``"ik"`` — batched multi-seed single-frame IK (built in: ``"branch"``, ``"native"``); the factory takes
``newton.ik.IKSolver``'s signature, then its solver-specific keywords::

    factory(model, n_problems, objectives, *, optimizer="lm", jacobian_mode=IKJacobianType.AUTODIFF,
            sampler="none", n_seeds=1, noise_std=0.1, rng_seed=12345, lambda_initial=0.1,
            lambda_factor=2.0, lambda_min=1e-5, lambda_max=1e10, rho_min=1e-3, joint_dof_mask=None,
            history_len=10, h0_scale=1.0, line_search_alphas=None, wolfe_c1=1e-4, wolfe_c2=0.9,
            **solver_specific) -> solver

``model`` is a ``newton.Model``, ``objectives`` a list of ``newton.ik`` objectives (built by the
caller, e.g. ``IKObjectivePosture`` for a posture) whose targets have ``n_problems`` entries. The
solver is a ``newton.ik.IKSolver``: ``step(joint_q_in, joint_q_out, iterations=50, step_size=1.0)``
(capturable) writes the best seed per problem (``(n_problems, joint_coord_count)``), ``costs`` holds the
per-seed costs after it and ``best_indices`` the seeds selected (``adapters.ik.best_costs(solver)``:
each problem's cost). Both built-ins accept ``sampler="protocol"`` (the paper's benchmark protocol:
with ``n_seeds=17``, seed 0 the input pose, the others uniform within the joint limits; and
``iterations=24`` to ``step``), with ``joint_dof_mask``. ``"branch"`` is ``adapters.ik.IKSolverBranch``
(solver-specific: ``locked_joints``, ``order``, ``schedule``, ``schedule_options``, ``specialize``; it
refuses ``optimizer="lbfgs"``), ``"native"`` is ``adapters.ik.IKSolverNative`` (Newton's ``IKSolver``
plus the protocol sampler; nothing solver-specific). An unknown keyword raises ``TypeError``.

``"trajectory"`` — LM over whole trajectories (built in: ``"branch"``, ``"native"``); the factory takes
``TrajectoryIKDense``'s signature, then its solver-specific keywords::

    factory(model, n_frames, objectives, n_problems=1, *, fixed_frames=(0,), frame_counts=None,
            lambda_initial=0.1, lambda_factor=2.0, lambda_min=1e-5, lambda_max=1e10, rho_min=1e-3,
            memory_budget=None, **solver_specific) -> solver

``objectives`` are Newton's per-frame objectives with targets sized ``n_problems * n_frames`` (row
``p * n_frames + t``) and ``adapters.trajectory.IKObjectiveSmoothness`` terms; the solver is a
``newton.ik.IKOptimizerLM`` over those rows: ``step(joint_q_in, joint_q_out, iterations=32)``
(capturable), ``compute_costs(joint_q)`` per trajectory. ``"native"`` is
``adapters.trajectory.TrajectoryIKDense`` (block-Thomas Cholesky on tiles), ``"branch"`` is
``adapters.trajectory.TrajectoryIKBranch`` (solver-specific: ``time``, ``schedule``,
``schedule_options``, ``specialize``).

``"contact"`` — articulated contact response in Newton's SolverSteel (built in: ``"branch"``,
``"native"``); the factory is ``newton.solvers.SolverSteel`` and takes its signature,
``factory(model, *, solve_mode="serial", iterations=12, ..., articulated_contact_response="immediate", ...)``,
then the solver-specific keywords; the solver is a ``SolverSteel``: ``step(state_in, state_out, control,
contacts, dt)``. ``"native"`` is ``SolverSteel`` itself, ``"branch"`` is
``adapters.contact.SolverSteelBranch`` (solver-specific: ``order``, ``schedule``, ``schedule_options``,
``specialize``).

Plug-ins
--------
Another installed package adds solvers without touching this one through the entry-point group
``newton_branch.solvers``; each entry is named ``"<kind>:<name>"`` and points at the factory::

    [project.entry-points."newton_branch.solvers"]
    "ik:my_solver" = "my_package.ik:make_solver"

Entry points are read on the first ``get``/``available`` and a factory is imported only when it is
asked for. The built-in solvers (``ik:branch``, ``ik:native``, ``trajectory:branch``, ``trajectory:native``,
``contact:branch``, ``contact:native``) are entry points of this package's own
``pyproject.toml``, like any plug-in (so the core never imports the adapters); ``register`` at run
time takes precedence over entry points.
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
