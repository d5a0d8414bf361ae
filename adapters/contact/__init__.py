"""Contact response in Newton's SolverSteel with generated kernels (paper Sec. IV-c).

* ``steel``: ``SolverSteelBranch`` (``newton.solvers.SolverSteel``'s signature plus ``order``,
  ``schedule``, ``schedule_options``, ``specialize``), ``check_steel``;
* ``inertia``: ``InertiaGroup``, the inertia problem ``H = M(q) + diag(R)`` of one size group and its solver;
* ``groups``: Steel's size groups as instances of one tree (``size_group``, ``articulation_tree``);
* ``_newton``: every Newton name the adapter relies on, private ones included, imported in one place.
"""

from .groups import ArticulationTree, SizeGroup, articulation_tree, size_group  # noqa: F401
from .inertia import InertiaGroup  # noqa: F401
from .steel import SolverSteelBranch, check_steel  # noqa: F401
