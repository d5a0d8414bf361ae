"""The cost model, now ``newton_branch.tuning.costmodel`` (this path re-exports it)."""

from newton_branch.tuning.costmodel import FORMAT, MODEL_FILE, N_COEFFICIENTS, CostModel, Fit, basis, features, fit, shipped  # noqa: F401
