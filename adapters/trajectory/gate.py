"""The trajectory linear-solve gate, now ``newton_branch.verify.trajectory`` (this path re-exports it)."""

from newton_branch.verify.trajectory import (  # noqa: F401
    GATED_PROBLEMS,
    RESIDUAL_TOL,
    STEP_TOL,
    band_matvec,
    band_solve,
    gated_problems,
    linear_solve_gate,
    of_solver,
    verdict,
)
