"""The one benchmark timing protocol (docs/design.md, paper Sec. V-A), shared by the scenes and the benchmarks.

The caller makes one eager call first (compilation and module loading stay out of the timed region).
On CUDA the work is then captured in a CUDA graph (``wp.ScopedCapture``), replayed ``warm`` times,
then ``timed`` times, each replay between two device synchronizations; on the CPU (no graphs) the
eager calls are timed the same way. The median is the reported time; transfers are never inside.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

WARM = 3
TIMED = 20  # single-frame IK and contact; trajectories take 10


@dataclass(frozen=True)
class Timing:
    """Times of one protocol run.

    Attributes:
        ms: Milliseconds per timed call (replay or eager call), in order.
        mode: ``"cuda_graph"``, ``"eager"``, or ``"eager (CUDA graph capture failed: ...)"``.
        warm: Untimed calls before the timed ones.
    """

    ms: tuple[float, ...]
    mode: str
    warm: int

    @property
    def median_ms(self) -> float:
        return statistics.median(self.ms)

    def describe(self) -> str:
        what = "CUDA graph replay" if self.mode == "cuda_graph" else "eager call"
        note = "" if self.mode in ("cuda_graph", "eager") else f" ({self.mode.split('(', 1)[1]}"
        return f"{what}, median of {len(self.ms)} synchronized after {self.warm} warm{note}"


def measure(work: Callable[[], None], device, warm: int = WARM, timed: int = TIMED) -> Timing:
    """Time ``work`` (one call of the complete application work) under the protocol; see the module docstring.

    Args:
        work: The calls to time; on CUDA it must be capturable (no host synchronization, no allocation).
        device: The Warp device it runs on.
        warm, timed: Untimed and timed calls (replays on CUDA).
    """
    import warp as wp

    device = wp.get_device(device)
    graph, mode = None, "eager"
    if device.is_cuda:
        try:
            with wp.ScopedCapture(device=device) as capture:
                work()
            graph, mode = capture.graph, "cuda_graph"
        except Exception as exc:  # noqa: BLE001 - time eager calls instead, and say why
            mode = f"eager (CUDA graph capture failed: {type(exc).__name__}: {exc})"
    call = (lambda: wp.capture_launch(graph)) if graph is not None else work
    times = []
    for k in range(warm + timed):
        wp.synchronize_device(device)
        t = time.perf_counter()
        call()
        wp.synchronize_device(device)
        if k >= warm:
            times.append((time.perf_counter() - t) * 1e3)
    return Timing(tuple(times), mode, warm)
