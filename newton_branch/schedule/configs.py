"""Named configurations, now ``newton_branch.tuning.configs`` (this path re-exports them)."""

from newton_branch.tuning.configs import (  # noqa: F401
    AUTO,
    ORDERS,
    TILE_BLOCK_DIMS,
    TIMES,
    Configuration,
    ConfigurationFormError,
    candidates,
    parse,
)
