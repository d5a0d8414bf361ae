"""``Staged``: the solver an adapter runs on now, and the switch from a quick configuration to the chosen one
when the chosen one's modules, compiled in another process (``background``), have landed in Warp's kernel cache.

With ``mode="background"`` the chosen (*final*) configuration is compiled without loading; if Warp's kernel
cache already holds its modules it is loaded and used at once. Otherwise the adapter's ``quick`` callable
names a configuration that compiles in seconds (``tuning.compile_bound.quick_configuration``), another
process compiles the final configuration's missing modules (those the quick one does not load itself), and
the quick one serves. ``poll()`` (the adapter calls it at the start of every ``step``) switches once they
have landed, never during a graph capture; a failed or killed compile keeps the quick configuration, warns
once and says why in ``report()``. The solvers switched from stay alive: a graph captured on one stays valid.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import warp as wp

from . import background, modules
from .background import Build, Unsendable


def capturing(device) -> bool:
    """Whether a graph capture is open on ``device`` (CUDA's stream capture, or Warp's CPU capture)."""
    return bool(device.is_capturing)


class Staged:
    """See the module docstring. ``quick(cached) -> (Build | None, why)`` picks the quick configuration,
    ``cached(build)`` saying whether a build's modules are all in the kernel cache.

    Attributes:
        solver: The ``br.Solver`` in use; configuration: its name; pending: the final one's name while it compiles,
            else ``None``; first: the name that served the first solve; final: the final ``Build``.
        state: ``"compiled"`` (at construction), ``"cached"``, ``"compiling"``, ``"switched"`` or ``"failed"``.
    """

    def __init__(self, who: str, problem, device, final: Build, mode: str,
                 quick: Callable[[Callable[[Build], bool]], tuple[Build | None, str]] | None = None):
        self.who, self.problem, self.device, self.final, self.mode = who, problem, wp.get_device(device), final, mode
        self.t0 = time.time()
        self.job = self.error = self.background_compile_s = self.switched_after_s = None
        self._final_solver, self._retired, self._callbacks, self._warned = None, [], [], False
        self.pending, self._quick_why = None, ""
        if mode == "wait":
            self._use(final.compile(problem, self.device), final.name, "compiled", "compile='wait': compiled at construction")
            return
        solver = final.compile(problem, self.device, load=False)
        if not modules.missing(solver):
            modules.finish(solver)
            self._use(solver, final.name, "cached", "its modules are in Warp's kernel cache")
            return
        seen = {final.name: False}

        def cached(build: Build) -> bool:  # each candidate's deferred solver is dropped at once: its workspace is not kept
            if build.name not in seen:
                try:
                    seen[build.name] = not modules.missing(build.compile(problem, self.device, load=False))
                except (ValueError, NotImplementedError):  # a candidate this problem or device refuses (memory, tiles)
                    seen[build.name] = False
            return seen[build.name]

        try:
            chosen, why = quick(cached) if quick is not None else (None, "no quick configuration offered: compiled at construction")
            quick_solver = None if chosen is None else chosen.compile(problem, self.device, load=False)
        except Exception as exc:  # noqa: BLE001 - the quick configuration is a help: without one, compile the chosen one here
            self._warn(f"{who}: no quick configuration ({type(exc).__name__}: {exc}); {final.name} is compiled at construction")
            chosen, why = None, f"no quick configuration ({type(exc).__name__}: {exc}): compiled at construction"
        if chosen is None:
            modules.finish(solver)
            self._use(solver, final.name, "compiled", why)
            return
        own = {(m.name, bd) for m, bd in modules.solver_modules(quick_solver)}
        names = [(m.name, bd) for m, bd in modules.missing(solver) if (m.name, bd) not in own]
        if not names:  # what the cache lacks, the quick configuration would compile too: nothing to gain
            modules.finish(solver)
            self._use(solver, final.name, "compiled", "the modules the kernel cache lacks are the quick configuration's too: compiled here")
            return
        try:
            self.job = background.start(problem, final, self.device, names)
        except (Unsendable, OSError) as exc:
            self._warn(f"{who}: {final.name} is compiled at construction instead of in another process: {exc} "
                       f"(compile='wait' says so without this warning)")
            modules.finish(solver)
            self._use(solver, final.name, "compiled", f"compiled at construction: {exc}")
            return
        modules.finish(quick_solver)
        self._quick_why = why
        self._use(quick_solver, chosen.name, "compiling", f"{why}; {final.name} compiles in another process")
        self._final_solver, self.pending = solver, final.name

    def _use(self, solver, name: str, state: str, why: str) -> None:
        self.solver, self.configuration, self.state, self.why = solver, name, state, why
        self.first = getattr(self, "first", name)

    def _warn(self, message: str) -> None:
        if not self._warned:
            self._warned = True
            warnings.warn(message, RuntimeWarning, stacklevel=4)

    def on_switch(self, callback: Callable[[str, str], None]) -> Callable:
        """Call ``callback(old_name, new_name)`` right after a switch (returns it: usable as a decorator)."""
        self._callbacks.append(callback)
        return callback

    def poll(self) -> bool:
        """Switch to the final configuration if its modules have landed (not while a graph capture is open);
        a compile found failed or killed keeps the quick one and warns once. Returns whether it switched now."""
        if self.state != "compiling":
            return False
        if self.job is not None:  # None: landed, the switch waiting for a capture to end
            code = self.job.poll()
            if code is None or not self._landed(code):
                return False
        return self._switch()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` seconds (``None``: as long as it takes) for the final configuration's modules,
        then switch (``poll``). Whether the final configuration is compiled now (``False``: timed out or failed)."""
        if self.state == "compiling" and self.job is not None and self.job.wait(timeout) is None:
            return False
        self.poll()
        return self.state in ("compiled", "cached", "switched") or (self.state == "compiling" and self.job is None)  # landed, in a capture

    def _landed(self, code: int) -> bool:
        """Whether the process that ended with ``code`` compiled everything; else fail with its reason."""
        result = self.job.result() or {}
        if code == 0 and result.get("ok"):
            self.background_compile_s = float(result["finished"]) - self.job.started
            left = modules.missing(self._final_solver)
            if not left:
                self.job.remove()
                self.job = None
                return True
            return self._fail(f"the compiling process ended, but {', '.join(m.name for m, _ in left)} are not in Warp's kernel cache")
        self.job.remove_leftovers()
        if result.get("error"):
            why = result["error"]
        elif code < 0:
            why = f"the compiling process was killed (signal {-code})"
        else:
            why = f"the compiling process exited with code {code}: {self.job.log_tail(400).strip() or 'no output'}"
        return self._fail(f"{why} (its log: {self.job.log_path})")

    def _fail(self, why: str) -> bool:
        self.error, self.state, self.pending, self._final_solver = why, "failed", None, None
        self.why = f"{self._quick_why}; the background compile of {self.final.name} failed, so it stays"
        self._warn(f"{self.who}: the background compile of {self.final.name} failed ({why}); solving on with {self.configuration}")
        return False

    def _switch(self) -> bool:
        if capturing(self.device):
            return False
        solver = self._final_solver
        try:
            modules.finish(solver)
        except Exception as exc:  # noqa: BLE001 - a module that will not load: keep solving on the quick one
            return self._fail(f"loading its modules failed: {type(exc).__name__}: {exc}")
        old, self._final_solver = self.configuration, None
        self._retired.append(self.solver)  # a graph captured on it keeps launching its kernels on its workspace
        self._use(solver, self.final.name, "switched", f"{self._quick_why}; {self.final.name} compiled in another process and took over")
        self.pending, self.switched_after_s = None, time.time() - self.t0
        for callback in list(self._callbacks):
            callback(old, self.final.name)
        return True

    def report(self) -> dict:
        """``mode``, ``first``, ``final``, ``configuration`` (in use), ``pending``, ``state``, ``why``,
        ``background_compile_s`` (from the other process's start to its end), ``switched_after_s`` (after
        construction), ``error``."""
        return {"mode": self.mode, "first": self.first, "final": self.final.name, "configuration": self.configuration,
                "pending": self.pending, "state": self.state, "why": self.why, "background_compile_s": self.background_compile_s,
                "switched_after_s": self.switched_after_s, "error": self.error}
