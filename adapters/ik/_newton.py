"""Newton's names the IK adapter relies on, imported in one place (Newton is pinned: ``newton==1.8.0``).

Public: ``newton.JointType`` and ``newton.ik``'s objectives, optimizers, solver and enums.

Private (no API promise; the exact pin keeps them, and the tests exercise each):

* ``jcalc_motion_subspace``, ``write_free_distance_motion_subspace``: what Newton's
  ``_compute_motion_subspace_2d`` kernel calls, so the adapter's kinematics refresh is bit-identical;
* ``limit_jacobian_fill`` (``_limit_jac_fill``): Newton's diagonal row fill of autodiff Jacobians;
* ``initialize_body_q`` (``_initialize_body_q``): ``IKOptimizerLM._alloc_solver_buffers``' seed of the
  batched body poses from ``Model.body_q`` (the adapter allocates the optimizer's buffers itself, all
  but the dense Jacobian);
* ``pull_seed`` (``_pull_seed``): ``IKSolver``'s per-solve seed draw;
* ``eval_fk_batched``: Newton's batched forward kinematics;
* ``SPECIALIZED_KERNELS``: the kernels ``IKOptimizerLM.__new__`` attaches to its cached per-model class.
"""

from newton import JointType  # noqa: F401
from newton._src.sim.articulation import jcalc_motion_subspace, write_free_distance_motion_subspace  # noqa: F401
from newton._src.sim.ik.ik_common import _initialize_body_q as initialize_body_q  # noqa: F401
from newton._src.sim.ik.ik_common import eval_fk_batched  # noqa: F401
from newton._src.sim.ik.ik_objectives import _limit_jac_fill as limit_jacobian_fill  # noqa: F401
from newton._src.sim.ik.ik_solver import _pull_seed as pull_seed  # noqa: F401
from newton.ik import (  # noqa: F401
    IKJacobianType,
    IKObjective,
    IKObjectiveJointLimit,
    IKObjectivePosition,
    IKObjectiveRotation,
    IKOptimizer,
    IKOptimizerLBFGS,
    IKOptimizerLM,
    IKSampler,
    IKSolver,
)

SPECIALIZED_KERNELS = ("_integrate_dq_dof", "_compute_motion_subspace_2d", "_fk_two_pass")


def enum_of(enum, value, who: str, what: str, extra: tuple = ()):
    """``value`` (a member of the ``str`` enum ``enum`` of ``newton.ik``, or its value) as a member, or as
    itself where it is one of ``extra`` (the adapter's own values).

    Raises:
        ValueError: Prefixed by ``who``, naming the argument ``what`` and every supported value.
    """
    if isinstance(value, enum) or value in extra:
        return value
    try:
        return enum(value)
    except (ValueError, TypeError):
        choices = ", ".join(repr(v) for v in (*(m.value for m in enum), *extra))
        raise ValueError(f"{who}: {what} {value!r}; choose one of {choices} (newton.ik.{enum.__name__})") from None

