"""Pausing Python's cyclic garbage collector while planning builds its many small tuples. Pure Python."""

from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def no_gc():
    """Pause the cyclic collector while planning.

    Planning allocates many small tuples and lists and no reference cycles. Left on, the collector
    would rescan them over and over; paused, the first young collection afterwards would still scan
    them all. So they leave as survivors: freeze + unfreeze moves them (with every other live object)
    to the oldest generation, which the collector visits rarely. Nothing is kept alive longer."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.unfreeze()
        if enabled:
            gc.enable()
