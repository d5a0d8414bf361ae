"""newton-branch: generated kernels for the structured linear solves of robotics (BRANCH).

Used as ``import newton_branch as br``. The three layers of the paper are three places here:

* problem — ``Articulation``, ``tangents``, ``twists``, ``blocks``, ``residual``, ``Problem``,
  ``quadratic``, ``damping``, ``per_instance`` and the sample types ``Body``, ``Dof``, ``Tangent``;
* plan — ``order`` (``tree``, ``dense``, ``frames``, ``eliminate``) and ``plan`` (symbolic; imports
  no Warp), whose ``Plan.report()`` is a ``PlanReport``;
* schedule and code generation — ``Schedule``, ``compile`` (a ``Solver``), and ``DofRows``, rows of a
  caller's dof array that ``Solver.solve`` reads right-hand sides from and writes solutions to.

Attributes load lazily, so ``import newton_branch`` and planning do not import Warp.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "Articulation": ".articulation",
    "BlockSlice": ".blocksets",
    "tangents": ".problem",
    "twists": ".problem",
    "blocks": ".problem",
    "Problem": ".problem",
    "residual": ".terms",
    "Residual": ".terms",
    "quadratic": ".terms",
    "damping": ".terms",
    "per_instance": ".terms",
    "Body": ".samples",
    "Dof": ".samples",
    "Tangent": ".samples",
    "position": ".samples",
    "rotation_error": ".samples",
    "plan": ".planner",
    "Plan": ".plan_types",
    "PlanReport": ".report",
    "Schedule": ".schedule",
    "compile": ".solver",
    "Solver": ".solver",
    "DofRows": ".dofrows",
}

__all__ = sorted(_EXPORTS) + ["order"]


def __getattr__(name):
    if name == "order":
        return importlib.import_module(".order", __name__)
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'newton_branch' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
