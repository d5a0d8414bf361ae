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
    contact_rows,
    copy_history,
    history_arrays,
    lockstep,
    match_rows,
    present_J,
    propagation_arrays,
    propagation_refusal,
    row_keys,
    substep_arrays,
    verdict,
)
