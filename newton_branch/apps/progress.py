"""Progress of the commands: one line per phase on stderr, and a start and an end line for every step that
can take more than a few seconds (compiling kernels above all), the one helper of every command.

``Progress()`` is the commands' log: ``log("message")`` prints ``[  12.3 s] message`` (seconds since the
command started) on stderr. ``step(log, what)`` wraps a long step for any such log (a ``Progress``, ``print``,
or ``None`` for silence)::

    with step(log, "building the contact solver", compiles=True) as s:
        solver = make_solver(...)
    # [   1.5 s] building the contact solver (a first run compiles its kernels: up to minutes) ...
    # [  39.6 s] building the contact solver: done in 38.1 s (3 of 9 Warp modules compiled, the others read from Warp's kernel cache)

With ``compiles=True`` the step counts the Warp modules it loads (``s.loaded``) and of those the ones added to
the kernel cache meanwhile (``s.compiled``); ``s.seconds`` is its wall time; ``count_modules()`` counts any block.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

COLD_STEP = "a first run compiles its kernels: up to minutes"


class Progress:
    """Compact progress lines on stderr, each with the seconds since the command started."""

    def __init__(self):
        self.t0 = time.perf_counter()

    def __call__(self, message: str) -> None:
        print(f"[{time.perf_counter() - self.t0:6.1f} s] {message}", file=sys.stderr, flush=True)


def plural(n: int, word: str, many: str | None = None) -> str:
    """``"1 problem"``, ``"2 problems"`` (``many``: an irregular plural)."""
    return f"{n} {word if n == 1 else (many or word + 's')}"


def kernel_cache_entries() -> set[str]:
    """The module folders (``wp_*``) in Warp's kernel cache now (empty where there is none yet). Initializes
    Warp first: before ``wp.init()`` the cache folder is not known yet, and a step that starts Warp would count
    the whole cache as compiled. Another process compiling into the same cache meanwhile counts too."""
    import warp as wp

    wp.init()
    d = wp.config.kernel_cache_dir
    try:
        return {e for e in os.listdir(d) if e.startswith("wp_")} if d else set()
    except OSError:
        return set()


def loaded_modules() -> set[tuple] | None:
    """The Warp modules loaded in this process, one ``(name, device context, block size)`` per binary;
    ``None`` where Warp's private module table is missing (then only compiled modules are counted)."""
    try:
        from warp._src import context as wpc  # private Warp API: the table of modules and their loaded binaries
    except ImportError:
        return None
    return {(m.name, *key) for m in list(wpc.user_modules.values()) for key in list(m.execs)}


def describe_cache(compiled: int, loaded: int | None = None) -> str:
    """What a step's module counts say about Warp's kernel cache: ``compiled`` modules added to it, of
    ``loaded`` modules loaded (``None``/0: not counted)."""
    if loaded and loaded >= compiled:  # one wording, warm or cold: a summary's form does not depend on the cache
        return f"{compiled} of {plural(loaded, 'Warp module')} compiled, the others read from Warp's kernel cache"
    if compiled == 0:
        return "every module from Warp's kernel cache"
    return f"{plural(compiled, 'Warp module')} compiled, the rest from Warp's kernel cache"


@dataclass
class Step:
    """A finished (or running) step: its wall ``seconds`` and, for ``compiles=True``, the Warp modules
    ``compiled`` into the kernel cache meanwhile and ``loaded`` in all (``None`` otherwise)."""

    seconds: float = 0.0
    compiled: int | None = None
    loaded: int | None = None

    def describe(self) -> str:
        """``describe_cache`` of the counts."""
        return describe_cache(self.compiled or 0, self.loaded)


@contextmanager
def count_modules() -> Iterator[Step]:
    """Count, around a block, the Warp modules compiled into the kernel cache and loaded (a ``Step``)."""
    out = Step()
    before, loaded = kernel_cache_entries(), loaded_modules()
    t0 = time.perf_counter()
    yield out
    out.seconds = time.perf_counter() - t0
    out.compiled = len(kernel_cache_entries() - before)
    after = loaded_modules()
    out.loaded = None if loaded is None or after is None else len(after - loaded)


@contextmanager
def step(log: Callable[[str], None] | None, what: str, *, compiles: bool = False, note: str | None = None) -> Iterator[Step]:
    """Log ``what ...`` before the block and ``what: done in S s`` after it (with the kernel cache's
    verdict when ``compiles``); nothing is logged when the block raises (the error says why).

    Args:
        log: Where the lines go (``None``: nowhere; the step is still timed and counted).
        what: The step, as a phrase (``"building the branch solver"``).
        compiles: The step may compile Warp modules: say so up front (``COLD_STEP``) and count them.
        note: Said in parentheses on the start line instead of ``COLD_STEP``.
    """
    if log:
        extra = note if note is not None else (COLD_STEP if compiles else None)
        log(f"{what}{f' ({extra})' if extra else ''} ...")
    if compiles:
        with count_modules() as out:
            yield out
    else:
        out = Step()
        t0 = time.perf_counter()
        yield out
        out.seconds = time.perf_counter() - t0
    if log:
        log(f"{what}: done in {out.seconds:.1f} s" + (f" ({out.describe()})" if out.compiled is not None else ""))
