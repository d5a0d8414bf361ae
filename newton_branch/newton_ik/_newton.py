"""Newton's names the IK adapter relies on, imported in one place (Newton is pinned: ``newton==1.8.0``).

Public: ``newton.JointType`` and ``newton.ik``'s objectives, optimizers, solver and enums. Private (no API
promise; the exact pin keeps them, and the tests exercise each):

* ``jcalc_motion_subspace``, ``write_free_distance_motion_subspace``: what Newton's motion-subspace kernel
  calls, so the adapter's kinematics refresh is bit-identical;
* ``limit_jacobian_fill`` (``_limit_jac_fill``): Newton's diagonal row fill of autodiff Jacobians;
* ``initialize_body_q``: the seed of the batched body poses (the adapter allocates the optimizer's buffers);
* ``pull_seed`` (``_pull_seed``): ``IKSolver``'s per-solve seed draw; ``eval_fk_batched``: batched FK;
* ``row_costs`` (``compute_costs``), ``accept_reject`` (``_accept_reject``): Newton's per-row cost and LM
  ratio test, reused per trajectory by the trajectory optimizers;
* ``SPECIALIZED_KERNELS``: the kernels ``IKOptimizerLM.__new__`` attaches to its cached per-model class.
"""

from newton import JointType  # noqa: F401
from newton._src.sim.articulation import jcalc_motion_subspace, write_free_distance_motion_subspace  # noqa: F401
from newton._src.sim.ik.ik_common import _initialize_body_q as initialize_body_q  # noqa: F401
from newton._src.sim.ik.ik_common import compute_costs as row_costs  # noqa: F401
from newton._src.sim.ik.ik_common import eval_fk_batched  # noqa: F401
from newton._src.sim.ik.ik_lm_optimizer import _accept_reject as accept_reject  # noqa: F401
from newton._src.sim.ik.ik_objectives import _limit_jac_fill as limit_jacobian_fill  # noqa: F401
from newton._src.sim.ik.ik_solver import _pull_seed as pull_seed  # noqa: F401
from newton._src.solvers.featherstone.kernels import jcalc_integrate, jcalc_transform  # noqa: F401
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


def specialized_instance(cls, model, n_batch: int, objectives, cache: dict):
    """An uninitialised instance of ``cls`` (a subclass of ``IKOptimizerLM``) carrying Newton's
    specialised kernels for this model, for ``cls.__new__``.

    ``IKOptimizerLM.__new__`` returns an instance of a cached class derived from ``IKOptimizerLM``
    itself, which would drop the subclass (its overrides and its ``__init__``). This takes Newton's
    kernels from that class (validating the model as native does) and builds a class on top of ``cls``
    instead, cached in ``cache`` per ``(cls, Newton's class)``.
    """
    base = type(IKOptimizerLM.__new__(IKOptimizerLM, model, n_batch, objectives))
    key = (cls, base)
    spec = cache.get(key)
    if spec is None:
        ns = {name: staticmethod(getattr(base, name)) for name in SPECIALIZED_KERNELS}
        ns["__module__"] = cls.__module__
        ns["__doc__"] = cls.__doc__
        spec = type(f"{cls.__name__}_{base.__name__}", (cls,), ns)
        cache[key] = spec
    return object.__new__(spec)


def newton_error(message: str, detail: str | None = None, cls: type[Exception] = ValueError) -> Exception:
    """The exception Newton 1.8 raises for the same bad input: its type and its exact message, so that code
    and tests written for Newton (``pytest.raises(ValueError, match="dtype wp.bool")``) see the same error.
    ``detail`` (what was given, what to do) is a note on it (PEP 678: printed under the message in a
    traceback, Python 3.11 and later; ``exc.__notes__``)."""
    exc = cls(message)
    if detail and hasattr(exc, "add_note"):
        exc.add_note(detail)
    return exc


def enum_of(enum, value, who: str, what: str, extra: tuple = ()):
    """``value`` (a member of the ``str`` enum ``enum`` of ``newton.ik``, or its value) as a member, or as
    itself where it is one of ``extra`` (the adapter's own values).

    Raises:
        ValueError: Newton's (``IKSolver`` converts its strings with ``enum(value)``):
            ``"'numeric' is not a valid IKJacobianType"``, with a note prefixed by ``who`` naming the
            argument ``what`` and every supported value.
    """
    if isinstance(value, enum) or value in extra:
        return value
    choices = ", ".join(repr(v) for v in (*(m.value for m in enum), *extra))
    detail = f"{who}: {what} {value!r}; choose one of {choices} (newton.ik.{enum.__name__})"
    try:
        return enum(value)
    except ValueError as exc:
        raise newton_error(str(exc), detail) from None
    except TypeError:
        raise newton_error(f"{value!r} is not a valid {enum.__name__}", detail) from None
