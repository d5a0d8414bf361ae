"""Newton's IK with generated kernels (paper Sec. IV-a), under Newton's own signatures:
``IKOptimizerBranch`` (``newton.ik.IKOptimizerLM``'s signature and positional order, plus its own
keywords), ``IKSolverBranch`` (``newton.ik.IKSolver``'s exact signature, ``IKOptimizerBranch`` inside),
``IKSolverNative`` (Newton's ``IKSolver`` plus the protocol sampler), the posture objective, and the
quality metrics and matched-accuracy gate shared by the benchmarks and scenes.

Code written for Newton runs unchanged with the class names swapped: ``IKSolverBranch(model=model,
n_problems=1, objectives=[...], lambda_initial=0.1, jacobian_mode=ik.IKJacobianType.ANALYTIC)`` then
``solver.step(joint_q_in, joint_q_out, iterations=24)``. The paper's benchmark protocol is
``sampler="protocol", n_seeds=17`` and ``iterations=24``; each problem's best cost after ``step`` is
``best_costs(solver)`` for any ``IKSolver``.

* ``optimizer``: ``IKOptimizerBranch``, ``default_configuration``, ``slow_to_compile``, ``NoDenseJacobianError``;
* ``kernels``: the optimizer's Warp kernels (kinematics refresh, gathers, step finish, cost and LM update);
* ``solver``: ``IKSolverBranch``, ``IKSolverNative`` (the registry's ``"branch"`` and ``"native"``),
  ``solve`` from target arrays;
* ``objective``: ``BranchObjective`` (an objective stated as a ``@br.residual``: the one path every
  objective takes, user-defined ones included), ``Links``, ``Dofs``;
* ``objectives``: ``IKObjectivePosture``, Newton's objectives as ``BranchObjective``s
  (``as_branch_objective``), ``validate_objectives``, ``make_objectives``;
* ``collision``: ``IKObjectiveSelfCollision``, ``IKObjectiveWorldCollision`` over link spheres;
* ``residuals``: Newton's objectives as ``@br.residual`` terms;
* ``metrics``: ``ik_metrics``, ``best_costs``, ``forward_kinematics`` (Newton's FK), and the gate of ``newton_branch.verify.ik``
  (``matched_accuracy``, ``compare_problems``) re-exported;
* ``model``: dof coordinates, locked joints, ``joint_dof_mask`` checks, the reduced articulation;
* ``setup``: ``IKSetup``, the set-up checked once and handed down (``IKSolverBranch`` to ``IKOptimizerBranch``);
* ``_newton``: every Newton name the adapter relies on, private ones included, imported in one place.
"""

from .collision import IKObjectiveSelfCollision, IKObjectiveWorldCollision, link_clearance, link_spheres, obstacle_clearance  # noqa: F401
from .metrics import (  # noqa: F401
    COST_ALLOWANCE,
    GATE_ABSOLUTE,
    GATE_RELATIVE,
    SUCCESS_POSITION,
    SUCCESS_ROTATION,
    best_costs,
    compare_problems,
    describe_problems,
    forward_kinematics,
    ik_metrics,
    matched_accuracy,
)
from .model import (  # noqa: F401
    QUATERNION_JOINTS,
    SCALAR_JOINTS,
    check_joint_dof_mask,
    dof_coordinates,
    held_dofs,
    link_bodies,
    locked_dof_mask,
    reduced_articulation,
    resolve_locked_joints,
)
from .objective import BranchObjective, Dofs, Links  # noqa: F401
from .objectives import IKObjectivePosture, as_branch_objective, make_objectives, validate_objectives  # noqa: F401
from .optimizer import (  # noqa: F401
    DENSE_REGISTER_FRONT_MAX_DOFS,
    JACOBIAN_MODES,
    NO_DENSE_JACOBIAN,
    ORDERS,
    SCHEDULES,
    SPECIALIZE_MAX_DOFS,
    SPECIALIZED_SCHEDULES,
    IKOptimizerBranch,
    NoDenseJacobianError,
    choose_configuration,
    default_configuration,
    slow_to_compile,
)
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
