"""The elimination plan (paper Sec. III-B), symbolic and Warp-free; ``br.plan(problem, order)`` builds one.

* ``symbolic``: the planner's view of a problem (numbered blocks, relations, sources; no arrays);
* ``order``: the four recipes (``tree``, ``dense``, ``frames``, ``eliminate``) and their concatenation;
* ``planner``: SUBSTITUTE and ELIMINATE over live blocks and sources, producing a ``Plan``;
* ``program``: the immutable ``Plan``, the front program (fronts, classes, messages, recipes, recoveries, storage layout);
* ``report``: ``PlanReport`` (paper Table II).

This package is callable: ``br.plan(problem, order, memory_budget=None)`` is ``planner.plan``.
"""

from __future__ import annotations

import sys
from types import ModuleType

from .planner import plan as _plan


class _CallablePackage(ModuleType):
    """``newton_branch.plan`` is both this package and the paper's ``br.plan(...)``: the import system
    binds the package to the parent's ``plan`` attribute, so the package itself plans when called."""

    def __call__(self, problem, order, memory_budget=None):
        return _plan(problem, order, memory_budget=memory_budget)


sys.modules[__name__].__class__ = _CallablePackage
