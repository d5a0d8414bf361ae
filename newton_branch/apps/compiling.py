"""The commands' side of a background compile (``runtime.staged``): progress lines while the chosen
configuration's kernels compile in another process (``settle``), and what ``newton-branch ik --json`` records
of it (``record``)."""

from __future__ import annotations

import time
from collections.abc import Callable

PROGRESS_EVERY_S = 15.0  # a "still compiling" line this often while the fast kernels compile


def settle(solver, log: Callable[[str], None] | None = None) -> bool:
    """Wait for ``solver``'s background compile, if one is pending, so that what follows (the timed solves) runs the
    chosen configuration: a start line, one every ``PROGRESS_EVERY_S`` seconds, and an end line on ``log``. Whether
    the chosen configuration runs now (``True`` also where nothing was pending; ``False``: the compile failed)."""
    pending = getattr(solver, "pending", None)
    if pending is None:
        return True
    first = solver.configuration["configuration"]
    if log:
        log(f"compiling the fast kernels ({pending}) in another process; solving meanwhile runs {first} ...")
    t0 = time.perf_counter()
    while not solver.wait_compiled(timeout=PROGRESS_EVERY_S):
        if solver.pending is None:  # failed: the solver warned and keeps the quick configuration
            if log:
                log(f"the background compile of {pending} failed ({solver.report()['compile']['error']}); {first} stays")
            return False
        if log:
            log(f"still compiling {pending}: {time.perf_counter() - t0:.0f} s")
    if log:
        log(f"{pending} compiled in another process in {solver.report()['compile']['background_compile_s']:.1f} s; it runs from now on")
    return True


def record(solver, first_solve_s: float) -> dict:
    """``first_solve_s`` (seconds from the command's start to its first solution), ``configurations``
    (``{"first": NAME, "final": NAME}``: what solved first and what runs at the end; ``None`` for a solver
    without configurations) and ``background_compile_s`` (``None`` where nothing compiled in the background)."""
    report = solver.report() if callable(getattr(solver, "report", None)) else {}
    staged = report.get("compile") or {}
    final = (getattr(solver, "configuration", None) or {}).get("configuration") if staged else None
    return {"first_solve_s": first_solve_s, "configurations": {"first": staged.get("first"), "final": final},
            "background_compile_s": staged.get("background_compile_s")}
