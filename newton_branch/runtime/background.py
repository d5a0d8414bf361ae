"""No wait for a cold compile: a solver's slow modules compile in another process while a quick configuration
solves, and the solver switches at the first step after they land in Warp's kernel cache (``Staged``).

The other process (this module run as a program on a RECIPE file, ``main``) rebuilds the same ``br.Solver``
from a pickle of the problem (arrays by value, ``@br.residual`` terms by module and name, the plan without
its caches) with this process's Warp settings and kernel cache, on the same device, and loads only the
modules named in the recipe; a module it cannot reproduce fails it. It runs at a lower priority, so this
process's Python, GIL and Warp's module lock stay free. Warp compiles each module into a folder of its own
and moves the files into the cache whole (``Module._compile``: ``safe_rename``, ``os.replace``), so a compile
cut short leaves no entry that ``Module.load`` would read; the folders a killed process leaves are removed.
``NEWTON_BRANCH_COMPILE=wait`` makes every ``compile="background"`` compile at construction instead.
"""

from __future__ import annotations

import atexit
import dataclasses
import importlib
import io
import json
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field

import warp as wp

from ..plan.program import Plan
from ..problem.terms import Residual
from ..schedule import Schedule
from . import modules
from .solver import compile as compile_solver

MODES = ("background", "wait")
ENV = "NEWTON_BRANCH_COMPILE"  # "wait": every compile="background" compiles at construction (test suites, timing harnesses)
NICE = 10  # the compiling process's priority below this one's: the first solves keep the CPU
# the other process lowers its priority before it imports anything (its start-up yields to this process too)
CHILD = (f"import os, runpy\ntry:\n    os.nice({NICE})\nexcept (AttributeError, OSError):\n    pass\n"
         "runpy.run_module('newton_branch.runtime.background', run_name='__main__')")
_NOT_COPIED = ("version", "kernel_cache_dir", "log_level", "print_launches")  # Warp settings the other process keeps its own of


class Unsendable(ValueError):
    """A problem that another process cannot rebuild (a term or function it cannot import by name)."""


def mode_of(compile: str, who: str) -> str:  # noqa: A002 - the adapters' keyword
    """``compile`` checked (``MODES``), then ``"wait"`` where ``NEWTON_BRANCH_COMPILE=wait`` says so.

    Raises:
        ValueError: Naming ``compile`` and the supported values (also for a bad ``NEWTON_BRANCH_COMPILE``).
    """
    if compile not in MODES:
        raise ValueError(f"{who}: compile={compile!r}; choose 'background' (the default: solve at once, switch when the fast "
                         f"kernels have compiled) or 'wait' (compile the chosen configuration at construction)")
    env = os.environ.get(ENV, "")
    if env not in ("", *MODES):
        raise ValueError(f"{who}: {ENV}={env!r}; set it to 'wait' (or 'background', or leave it unset)")
    return "wait" if env == "wait" else compile


@dataclass(frozen=True)
class Build:
    """One configuration of a problem, ready for ``br.compile``: its ``name`` (``tuning.configs`` spelling), the
    ``plan``, the ``br.Schedule`` constructor ``schedule`` and its ``schedule_options``, ``specialize``, and
    ``br.compile``'s other keywords (``options``: ``resolve``, ``columns``, ...)."""

    name: str
    plan: object
    schedule: str
    schedule_options: dict = field(default_factory=dict)
    specialize: bool = False
    options: dict = field(default_factory=dict)

    def compile(self, problem, device, load: bool = True):
        """``br.compile`` of this configuration bound to ``problem``; ``load=False``: no module loaded
        (``modules.deferred``; ``modules.finish`` loads them)."""
        schedule = getattr(Schedule, self.schedule)(self.plan, **self.schedule_options)
        if load:
            return compile_solver(self.plan, schedule, device=device, specialize=self.specialize, problem=problem, **self.options)
        with modules.deferred():
            return compile_solver(self.plan, schedule, device=device, specialize=self.specialize, problem=problem, **self.options)


# -- the recipe: what another process needs to rebuild a solver ------------------------------------------------


def _array(values, dtype, device):
    return wp.array(values, dtype=dtype, device=device)


def _named(module: str, qualname: str):
    obj = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part)
    return obj


def _plan(fields: dict) -> Plan:
    return Plan(**fields)


class _Pickler(pickle.Pickler):
    """Warp arrays by value on their device's alias, devices by alias, ``@br.residual`` terms by module and
    name (checked here), plans without their caches (a weak reference to their problem)."""

    def reducer_override(self, obj):
        if isinstance(obj, wp.array):
            return _array, (obj.numpy().copy(), obj.dtype, obj.device.alias)
        if isinstance(obj, wp.Device):
            return wp.get_device, (obj.alias,)
        if isinstance(obj, Residual):
            where = (obj.fn.__module__, obj.fn.__qualname__)
            try:
                same = _named(*where) is obj
            except Exception:  # noqa: BLE001 - any failure to import it means another process cannot either
                same = False
            if not same or where[0] == "__main__":
                raise Unsendable(f"residual {obj.name!r} ({where[0]}.{where[1]}) cannot be imported by name in another process; "
                                 f"define it at the top level of an importable module")
            return _named, where
        if isinstance(obj, Plan):
            return _plan, ({f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.name != "_cache"},)
        return NotImplemented


def dumps(obj) -> bytes:
    """``obj`` pickled for another process (``_Pickler``).

    Raises:
        Unsendable: Naming what cannot be rebuilt there (a term, function or object pickle cannot carry).
    """
    buf = io.BytesIO()
    try:
        _Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    except Unsendable:
        raise
    except Exception as exc:  # noqa: BLE001 - pickle's errors name the object
        raise Unsendable(f"the problem cannot be sent to another process: {exc}") from exc
    return buf.getvalue()


def warp_settings() -> dict:
    """This process's Warp settings that decide a module's hash or its compile (all of ``wp.config`` but
    ``_NOT_COPIED``): the other process compiles the very modules this one will look up."""
    return {k: v for k, v in vars(wp.config).items() if not k.startswith("_") and k not in _NOT_COPIED
            and isinstance(v, (bool, int, float, str, type(None), wp.config.LaunchArrayAccessMode, wp.config.DeterministicMode))}


def _cache_env(cache_dir: str) -> dict:
    """``WARP_CACHE_PATH`` that makes a fresh process use ``cache_dir`` (Warp appends its version), or ``{}``."""
    base, version = os.path.split(os.path.normpath(cache_dir))
    return {"WARP_CACHE_PATH": base} if version == wp.config.version else {}


# -- the other process ------------------------------------------------------------------------------------------

_LIVE: dict = {}  # the compiles still running, by (kernel cache, device, modules)


@atexit.register
def _stop_all() -> None:
    """At exit, stop every compile still running (Warp's cache stays whole, ``BackgroundCompile.stop``)."""
    for job in list(_LIVE.values()):
        job.stop()


def start(problem, build: Build, device, names: list[tuple]) -> BackgroundCompile:
    """A process compiling ``names`` of ``build`` on ``device``: the one already running for the same modules (two
    solvers of one robot at different batch sizes share their modules), else a new ``BackgroundCompile``.

    Raises:
        Unsendable: The problem cannot be rebuilt in another process (``dumps``).
    """
    wp.init()
    key = (wp.config.kernel_cache_dir, wp.get_device(device).alias, frozenset(map(tuple, names)))
    job = _LIVE.get(key)
    if job is None or job.poll() is not None:
        job = BackgroundCompile(problem, build, device, names)
        _LIVE[key] = job
    return job


class BackgroundCompile:
    """One other process compiling ``names`` (``(module name, block_dim)``) of ``build`` on ``device``.

    Attributes:
        process: The ``subprocess.Popen``; started: ``time.time()`` at its start; folder: recipe, result, log.
        cache_dir: The kernel cache it compiles into (this process's).
    """

    def __init__(self, problem, build: Build, device, names: list[tuple]):
        wp.init()
        self.cache_dir, self._result = wp.config.kernel_cache_dir, None
        payload = dumps((problem, build))  # Unsendable before any process starts
        self.folder = tempfile.mkdtemp(prefix="newton-branch-compile-")
        self.recipe = os.path.join(self.folder, "recipe.pkl")
        self.result_path = os.path.join(self.folder, "result.json")
        self.log_path = os.path.join(self.folder, "log.txt")
        header = {"sys_path": list(sys.path), "settings": warp_settings(), "cache_dir": self.cache_dir, "device": wp.get_device(device).alias,
                  "modules": [list(n) for n in names], "result": self.result_path}
        with open(self.recipe, "wb") as f:
            pickle.dump(header, f)
            f.write(payload)
        env = {**os.environ, **_cache_env(self.cache_dir), "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        env.pop(ENV, None)
        self.started = time.time()
        with open(self.log_path, "wb") as log:
            self.process = subprocess.Popen([sys.executable, "-c", CHILD, self.recipe], stdin=subprocess.DEVNULL, stdout=log,
                                            stderr=subprocess.STDOUT, env=env)

    def poll(self) -> int | None:
        """Its exit code, or ``None`` while it runs."""
        return self._ended(self.process.poll())

    def wait(self, timeout: float | None = None) -> int | None:
        """Wait up to ``timeout`` seconds (``None``: until it ends); its exit code, or ``None`` if still running."""
        try:
            return self._ended(self.process.wait(timeout))
        except subprocess.TimeoutExpired:
            return None

    def _ended(self, code: int | None) -> int | None:
        if code is not None:
            for key in [k for k, job in _LIVE.items() if job is self]:
                del _LIVE[key]
        return code

    def remove(self) -> None:
        """Remove its folder (recipe, result, log): after a compile that landed."""
        shutil.rmtree(self.folder, ignore_errors=True)

    def result(self) -> dict | None:
        """What the process wrote at its end (``ok``, ``seconds``, ``finished``, ``modules``, ``error``), or ``None``;
        read once after it ended (the solvers sharing it read the same)."""
        if self._result is None and self.poll() is not None:
            try:
                with open(self.result_path) as f:
                    self._result = json.load(f)
            except (OSError, ValueError):
                pass
        return self._result

    def log_tail(self, n: int = 2000) -> str:
        """The last ``n`` characters of its output."""
        try:
            with open(self.log_path, errors="replace") as f:
                return f.read()[-n:]
        except OSError:
            return ""

    def stop(self) -> None:
        """Kill it if it runs, then remove the build folders it left in the kernel cache (``wp_*_p<pid>_t*``:
        Warp's unfinished compiles, never read as cache entries) and its own folder."""
        if self.process.poll() is None:
            self.process.kill()
        self._ended(self.process.wait())
        self.remove_leftovers()
        self.remove()

    def remove_leftovers(self) -> list[str]:
        """Remove the build folders of this process left in the kernel cache; their names."""
        mark = f"_p{self.process.pid}_t"
        try:
            names = [e for e in os.listdir(self.cache_dir) if e.startswith("wp_") and mark in e]
        except OSError:
            return []
        for name in names:
            shutil.rmtree(os.path.join(self.cache_dir, name), ignore_errors=True)
        return names


def _write_json(path: str, data: dict) -> None:
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(data, f)
    os.replace(tmp, path)


def main(argv=None) -> int:
    """The other process: rebuild the recipe's solver without loading it, then load (compile) the modules the
    recipe names; write the result JSON (``ok``, ``seconds``, ``finished``, ``modules``, ``error``; ``init_s``,
    ``rebuild_s``: Warp's start, the rebuild). Exit 0 or 1."""
    t0, started = time.perf_counter(), time.time()
    recipe = (argv if argv is not None else sys.argv[1:])[-1]
    with open(recipe, "rb") as f:
        header = pickle.load(f)
        sys.path[:0] = [p for p in header["sys_path"] if p not in sys.path]
        for k, v in header["settings"].items():
            setattr(wp.config, k, v)
        wp.config.log_level = wp.LOG_WARNING
        out = {"ok": False, "started": started, "modules": [], "error": None}
        try:
            wp.init()
            if os.path.realpath(wp.config.kernel_cache_dir) != os.path.realpath(header["cache_dir"]):
                wp.config.kernel_cache_dir = header["cache_dir"]
            out["init_s"] = time.perf_counter() - t0
            problem, build = pickle.load(f)
            device = wp.get_device(header["device"])
            solver = build.compile(problem, device, load=False)
            out["rebuild_s"] = time.perf_counter() - t0 - out["init_s"]
            found = {(m.name, bd): m for m, bd in modules.solver_modules(solver)}
            wanted = [tuple(n) for n in header["modules"]]
            lost = [n for n in wanted if n not in found]
            if lost:
                raise RuntimeError(f"modules {', '.join(f'{n} (block_dim {bd})' for n, bd in lost)} of {build.name} were not "
                                   f"reproduced here (found {', '.join(sorted(n for n, _ in found))})")
            for name, bd in wanted:
                t1 = time.perf_counter()
                compiled = not modules.is_cached(found[name, bd], device, bd)
                found[name, bd].load(device, block_dim=bd)
                out["modules"].append({"module": name, "block_dim": bd, "seconds": time.perf_counter() - t1, "compiled": compiled})
            out["ok"] = True
        except Exception as exc:  # noqa: BLE001 - every failure goes back to the solver, which keeps its quick configuration
            out["error"] = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
        out.update(seconds=time.perf_counter() - t0, finished=time.time())
        _write_json(header["result"], out)
    return 0 if out["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
