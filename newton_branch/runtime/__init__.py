"""The compiled solver: ``br.compile``, ``Solver`` and its drivers (one per worker kind), binding of the
problem's arrays to the device, module loading and timing, the row tables of reads and writes, and the
background compile (``background``: another process compiles a solver's modules; ``staged``: the switch).

Importing it lowers Warp's log level from its default so that Warp's per-module load lines stay quiet,
unless the level was set before (``warp_log``)."""

from .warp_log import quiet_warp_by_default

quiet_warp_by_default()
