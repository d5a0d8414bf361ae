"""Newton's IK with generated kernels (paper Sec. IV-a): ``IKOptimizerBranch`` (a drop-in
``newton.ik.IKOptimizerLM``), the multi-start solver, the posture objective, and the quality metrics
and matched-accuracy gate shared by the benchmarks and scenes.

* ``optimizer``: ``IKOptimizerBranch`` and ``default_configuration``;
* ``solver``: multi-start solving, ``solve`` from target arrays, the registry factories;
* ``objectives``: ``IKObjectivePosture``, ``validate_objectives``, ``make_objectives``;
* ``residuals``: Newton's objectives as ``@br.residual`` terms;
* ``metrics``: ``ik_metrics``, ``matched_accuracy``, ``compare_problems``, ``forward_kinematics``;
* ``model``: dof coordinates, locked joints, the reduced articulation;
* ``_newton``: every Newton name the adapter relies on, private ones included, imported in one place.
"""

from .metrics import (  # noqa: F401
    COST_ALLOWANCE,
    GATE_ABSOLUTE,
    GATE_RELATIVE,
    SUCCESS_POSITION,
    SUCCESS_ROTATION,
    compare_problems,
    describe_problems,
    forward_kinematics,
    ik_metrics,
    matched_accuracy,
)
from .model import (  # noqa: F401
    SCALAR_JOINTS,
    dof_coordinates,
    locked_dof_mask,
    reduced_articulation,
    resolve_locked_joints,
)
from .objectives import IKObjectivePosture, make_objectives, validate_objectives  # noqa: F401
from .optimizer import ORDERS, SCHEDULES, SPECIALIZE_MAX_DOFS, SPECIALIZED_SCHEDULES, IKOptimizerBranch, default_configuration  # noqa: F401
from .solver import BRANCH_OPTIONS, NATIVE_OPTIONS, IKResult, MultiStartIK, branch_factory, native_factory, solve  # noqa: F401
