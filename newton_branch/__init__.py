"""newton-branch: generated kernels for the structured linear solves of robotics (BRANCH).

Used as ``import newton_branch as br``. The paper's layers are folders, each with one job (docs/design.md):

* ``problem/``: ``Articulation``, ``tangents``, ``twists``, ``blocks``, ``residual``, ``Problem``, ``quadratic``,
  ``coupling``, ``damping``, ``per_instance``, the samples ``Body``, ``Dof``, ``Tangent``, and ``DofRows``;
* ``plan/``: ``order`` (``tree``, ``dense``, ``frames``, ``eliminate``) and ``plan`` (no Warp; ``PlanReport``);
* ``schedule/``: ``Schedule`` (no Warp); ``codegen/``: the kernels; ``runtime/``: ``compile`` (a ``Solver``);
* ``reference/``: the float64 ``oracle``; ``assets``: the robot files; ``registry``: solvers by name;
* ``apps/`` and ``adapters/`` sit on top and are never imported here; ``tune`` (``apps.tune.tune``) is the
  one application entry, loaded on first use only (``_APPLICATIONS``).

Attributes load lazily, so ``import newton_branch`` and planning do not import Warp.
"""

from __future__ import annotations

import importlib

from .version import __version__  # noqa: F401 - the package's version

_EXPORTS = {
    "Articulation": ".problem.articulation",
    "BlockSlice": ".problem.blocksets",
    "tangents": ".problem.problem",
    "twists": ".problem.problem",
    "blocks": ".problem.problem",
    "Problem": ".problem.problem",
    "residual": ".problem.terms",
    "Residual": ".problem.terms",
    "quadratic": ".problem.terms",
    "coupling": ".problem.terms",
    "damping": ".problem.terms",
    "per_instance": ".problem.terms",
    "Body": ".problem.samples",
    "Dof": ".problem.samples",
    "Tangent": ".problem.samples",
    "position": ".problem.samples",
    "rotation_error": ".problem.samples",
    "DofRows": ".problem.dofrows",
    "Plan": ".plan.program",
    "PlanReport": ".plan.report",
    "Schedule": ".schedule.schedule",
    "compile": ".runtime.solver",
    "Solver": ".runtime.solver",
}
# documented entries into the application layer (docs/cli.md): resolved on first use, outside the core's exports
_APPLICATIONS = {"tune": "newton_branch.apps.tune"}
_MODULES = {"plan": ".plan", "order": ".plan.order", "oracle": ".reference.oracle", "assets": ".assets", "registry": ".registry"}

__all__ = sorted(_EXPORTS) + sorted(_MODULES) + sorted(_APPLICATIONS)


def __getattr__(name):
    if name in _MODULES:  # ``plan`` is a callable package: br.plan(problem, order)
        return importlib.import_module(_MODULES[name], __name__)
    module = _EXPORTS.get(name) or _APPLICATIONS.get(name)
    if module is None:
        raise AttributeError(f"module 'newton_branch' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
