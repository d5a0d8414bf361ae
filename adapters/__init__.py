"""Newton translations, installed as ``newton_branch.adapters``: ``ik/``, ``trajectory/``, ``contact/`` (``robots``: the
old path of ``newton_branch.apps.robots``); ``staging``: what the IK and trajectory adapters show of a background compile.

Importing any of them lowers Warp's log level from its default so that Warp's per-module load lines stay
quiet, unless the level was set before (``newton_branch.runtime.warp_log``)."""

from newton_branch.runtime.warp_log import quiet_warp_by_default

quiet_warp_by_default()
