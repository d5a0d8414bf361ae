"""Contact response in Newton's SolverSteel with generated kernels (paper Sec. IV-c).

* ``SolverSteel``: Newton's own solver, re-exported (the registry's ``"native"``);
* ``steel``: ``SolverSteelBranch`` (``newton.solvers.SolverSteel``'s signature plus ``order``,
  ``schedule``, ``schedule_options``, ``specialize``), ``check_steel``, ``native_dense`` (Steel pinned to
  its general dense path: the gate's reference);
* ``inertia``: ``InertiaGroup``, the inertia problem ``H = M(q) + diag(R)`` of one size group and its solver;
* ``gate``: ``newton_branch.verify.contact``, the per-substep comparison with native (``lockstep``, ``verdict``);
* ``groups``: Steel's size groups as instances of one tree (``size_group``, ``articulation_tree``);
* ``_newton``: every Newton name the adapter relies on, private ones included, imported in one place.
"""

from newton_branch.verify import contact as gate  # noqa: F401

from ._newton import SolverSteel  # noqa: F401  (Newton's own class: the registry's contact:native)
from .groups import ArticulationTree, SizeGroup, articulation_tree, size_group  # noqa: F401
from .inertia import InertiaGroup  # noqa: F401
from .steel import SolverSteelBranch, check_steel, native_dense  # noqa: F401
