"""The contact gate, now ``newton_branch.verify.contact`` (this path re-exports it)."""

from newton_branch.verify.contact import (  # noqa: F401
    COMPARED,
    FAMILIES,
    GATE,
    ORDER_DEPENDENT,
    _body_impulses,
    _dof_impulses,
    _identity,
    active_bodies,
    compare_substep,
    copy_history,
    history_arrays,
    lockstep,
    match_rows,
    propagation_arrays,
    propagation_refusal,
    substep_arrays,
    verdict,
)
