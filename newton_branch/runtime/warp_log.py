"""Warp's informational lines, quiet by default under newton-branch.

At Warp's default log level (``wp.LOG_INFO``) every module Warp loads prints a line on stdout
(``Module newton_branch.runtime.rows 5ec8ce4 load on device 'cpu' took 0.40 ms  (cached)``), a dozen per
solver, and its first use prints an init banner. The first time newton-branch's runtime or adapters are
imported, ``quiet_warp_by_default`` lowers the level to ``wp.LOG_WARNING`` (warnings and errors still
show) if it is still Warp's default; a level set before (``wp.config.log_level = wp.LOG_DEBUG``) is kept,
and so is any level set afterwards: to see the lines again, set ``wp.config.log_level = wp.LOG_INFO``
after importing (the command line: ``--verbose``). Warp 1.19 has no ``wp.config.quiet``; its log level
is the switch.
"""

from __future__ import annotations

import warp as wp

_decided = False


def quiet_warp_by_default() -> bool:
    """Lower ``wp.config.log_level`` from Warp's default ``LOG_INFO`` to ``LOG_WARNING``, once per process;
    ``True`` where it did. A level other than the default is the user's choice and stays."""
    global _decided
    if _decided:
        return False
    _decided = True
    if wp.config.log_level != wp.LOG_INFO:
        return False
    wp.config.log_level = wp.LOG_WARNING
    return True


def set_verbose(verbose: bool) -> None:
    """The command line's ``--verbose``: Warp's default level (module-load lines and banner) or ``LOG_WARNING``."""
    global _decided
    _decided = True
    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING
