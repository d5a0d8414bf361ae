"""Newton's IK with generated kernels (paper Sec. IV-a), under Newton's own signatures: ``IKOptimizerBranch``
(``IKOptimizerLM``'s), ``IKSolverBranch`` and ``IKSolverNative`` (``IKSolver``'s; the paper's protocol is
``sampler="protocol", n_seeds=17``, ``iterations=24``): code written for Newton runs with the names swapped.

* ``optimizer``: ``IKOptimizerBranch`` (its ``"auto"``: ``tuning.ik``), ``NoDenseJacobianError``; ``kernels``: its kernels;
* ``setup``: ``IKSetup``, the set-up checked once and handed down (``IKSolverBranch`` to its optimizer);
* ``solver``: ``IKSolverBranch``, ``IKSolverNative`` (the registry's ``"branch"``, ``"native"``), ``solve``;
* ``collision``: ``IKObjectiveSelfCollision``, ``IKObjectiveWorldCollision`` over link spheres;
* ``metrics``: ``ik_metrics``, ``best_costs``, ``forward_kinematics``.

The objectives (``BranchObjective``, ``Links``, ``Dofs``, ``IKObjectivePosture``, Newton's objectives as
``BranchObjective``s), the model's coordinates and Newton's names live a layer down, in
``newton_branch.newton_ik`` (the trajectory baseline builds on them too); this package exports them, with
``verify.ik``'s gate, under the names users import from here.
"""

from newton_branch.newton_ik.model import (  # noqa: F401
    QUATERNION_JOINTS,
    SCALAR_JOINTS,
    check_joint_dof_mask,
    dof_coordinates,
    forward_kinematics,  # noqa: F401
    held_dofs,
    link_bodies,
    locked_dof_mask,
    reduced_articulation,
    resolve_locked_joints,
)
from newton_branch.newton_ik.objective import BranchObjective, Dofs, Links  # noqa: F401
from newton_branch.newton_ik.objectives import IKObjectivePosture, as_branch_objective, make_objectives, validate_objectives  # noqa: F401
from newton_branch.schedule.schedule import KINDS as SCHEDULES  # noqa: F401
from newton_branch.schedule.schedule import SPECIALIZED_KINDS as SPECIALIZED_SCHEDULES  # noqa: F401
from newton_branch.tuning.compile_bound import DENSE_REGISTER_FRONT_MAX_DOFS, SPECIALIZE_MAX_DOFS, slow_to_compile  # noqa: F401
from newton_branch.tuning.configs import ORDERS  # noqa: F401
from newton_branch.tuning.ik import choose_configuration, default_configuration  # noqa: F401
from newton_branch.verify.ik import (  # noqa: F401
    COST_ALLOWANCE,
    GATE_ABSOLUTE,
    GATE_RELATIVE,
    SUCCESS_POSITION,
    SUCCESS_ROTATION,
    compare_problems,
    describe_problems,
    matched_accuracy,
)

from .collision import IKObjectiveSelfCollision, IKObjectiveWorldCollision, link_clearance, link_spheres, obstacle_clearance  # noqa: F401
from .metrics import best_costs, ik_metrics  # noqa: F401
from .optimizer import JACOBIAN_MODES, NO_DENSE_JACOBIAN, IKOptimizerBranch, NoDenseJacobianError  # noqa: F401
from .setup import IKSetup  # noqa: F401
from .solver import (  # noqa: F401
    BRANCH_KEYWORDS,
    BRANCH_OPTIONS,
    NATIVE_OPTIONS,
    PROTOCOL,
    SAMPLERS,
    IKResult,
    IKSolverBranch,
    IKSolverNative,
    solve,
)
