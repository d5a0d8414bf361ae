"""The tuning cache and ``choose``, now ``newton_branch.tuning.cache`` and ``newton_branch.tuning.choose``
(this path re-exports them; the cache file's format is unchanged)."""

from newton_branch.tuning.cache import (  # noqa: F401
    ENV,
    FORMAT,
    KEY_FIELDS,
    VERSION,
    TuningCache,
    TuningCacheWarning,
    cell_key,
    default_path,
    device_identity,
    stack_versions,
)
from newton_branch.tuning.choose import choose  # noqa: F401
from newton_branch.tuning.configs import AUTO  # noqa: F401
