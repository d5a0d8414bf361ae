"""The compile bound: which configurations ``"auto"`` and the tuner leave out because they would compile cold
for longer than native's own first call (``slow_to_compile``, ``native_cold_compile_seconds``), and which
configuration serves the first solves while the chosen one compiles in the background (``quick_configuration``,
``front_compile_seconds``). Reasons and measurements: docs/decisions.md."""

from __future__ import annotations

from typing import TYPE_CHECKING

from newton_branch.schedule import Schedule

from .configs import Configuration

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

SPECIALIZE_MAX_DOFS = 32  # on the CPU, above this the plan-specialised serial module takes minutes to compile cold


# Newton's IKOptimizerLM compiles cold at its first call in about a + b * dofs seconds on the GPU machine
# (docs/decisions.md, "The compile bound"): the bound a configuration "auto" and the tuner may choose must stay under
NATIVE_COLD_COMPILE_S = (109.0, 1.34)
# of a configuration's cold compile, the modules every IK configuration adds besides its front kernels
# (linearize, evaluate, the optimizer's, row tables, ...)
LIBRARY_COMPILE_S = 12.0
# the dense plan's one n x n front as a register matrix in a plan-specialised serial or instance-blocks
# kernel compiles in about n^3 (docs/decisions.md, "The compile bound")
DENSE_REGISTER_FRONT_MAX_DOFS = 16


def native_cold_compile_seconds(n_dofs: int) -> float:
    """Predicted seconds of Newton's ``IKOptimizerLM`` first call compiling cold on the GPU machine for a
    robot of ``n_dofs`` solved dofs (``NATIVE_COLD_COMPILE_S``): the compile bound."""
    a, b = NATIVE_COLD_COMPILE_S
    return a + b * n_dofs


def predicted_cold_compile_seconds(config: Configuration, plan_of) -> float | None:
    """Predicted cold NVRTC seconds of ``config``'s modules on the GPU machine (its plan-specialised
    serial or instance-blocks front module, ``codegen.specialized``, plus ``LIBRARY_COMPILE_S``), or
    ``None`` for the configurations the model does not cover (table-driven and tile schedules: small
    modules shared across plans)."""
    if not (config.specialize and config.schedule in ("serial", "instance_blocks")):
        return None
    from newton_branch.codegen import specialized

    plan = plan_of(config.order)
    n_bytes = specialized.text_bytes(plan, getattr(Schedule, config.schedule)(plan))
    return specialized.predicted_compile_seconds(config.schedule, n_bytes) + LIBRARY_COMPILE_S


def slow_to_compile(config: Configuration, n_dofs: int, cuda: bool, plan_of=None) -> str | None:
    """Why ``config`` is left out of ``"auto"`` and of the tuner's candidates on this device, or ``None``.

    * Above ``SPECIALIZE_MAX_DOFS`` solved dofs: on the CPU the plan-specialised serial schedule (one
      straight-line kernel per plan) takes minutes to compile cold (see ``tuning.ik.default_configuration``); on
      either device the dense plan's plan-specialised serial and instance-blocks kernels hold its one
      ``n x n`` front in registers as straight-line code (docs/decisions.md, "The compile bound").
    * On CUDA, the dense plan's plan-specialised serial and instance-blocks kernels above
      ``DENSE_REGISTER_FRONT_MAX_DOFS`` (their compile grows about as the front's size cubed).
    * On CUDA, with ``plan_of`` (``order -> plan`` of the problem): a configuration whose predicted cold
      compile (``predicted_cold_compile_seconds``) exceeds native's (``native_cold_compile_seconds``):
      compile time is a bound relative to native's, never a reason to run a slower kernel.
    """
    if config.specialize and n_dofs > SPECIALIZE_MAX_DOFS:
        if config.order == "dense" and config.schedule in ("serial", "instance_blocks"):
            return f"dense plan, plan-specialised {config.schedule} above {SPECIALIZE_MAX_DOFS} dofs: one {n_dofs} x {n_dofs} register front, compiles for many minutes"
        if not cuda and config.schedule == "serial":
            return f"plan-specialised serial above {SPECIALIZE_MAX_DOFS} dofs on the CPU: minutes of cold compile"
    if cuda and config.specialize and config.order == "dense" and config.schedule in ("serial", "instance_blocks") \
            and n_dofs > DENSE_REGISTER_FRONT_MAX_DOFS:
        return (f"dense plan, plan-specialised {config.schedule} above {DENSE_REGISTER_FRONT_MAX_DOFS} dofs on CUDA: one {n_dofs} x {n_dofs} "
                f"register front, its cold NVRTC compile grows as the front's size cubed (43 s at 18 dofs on a 2-core CPU)")
    if cuda and plan_of is not None:
        seconds = predicted_cold_compile_seconds(config, plan_of)
        bound = native_cold_compile_seconds(n_dofs)
        if seconds is not None and seconds > bound:
            return (f"plan-specialised {config.schedule}: about {seconds:.0f} s of cold NVRTC compile predicted with the other "
                    f"modules, over the {bound:.0f} s native's first call is predicted to compile cold ({n_dofs} dofs)")
    return None


# A configuration whose front modules are predicted to compile cold within this many seconds (on the GPU
# machine for CUDA, on the 2-core CPU otherwise) is compiled at construction; a slower one compiles in another
# process while a quicker one serves the first solves (``quick_configuration``; docs/newton.md, "The first solve")
QUICK_COMPILE_S = 10.0
# the table-driven thread and lane schedules' front modules (serial, levels, paths, instance_blocks without
# specialize): robot-independent kernels, read from the kernel cache once any plan compiled them; cold, 0.1-5 s
# on the H200 machine with 40 processes compiling at once (bench/results/h200-2026-12-24/cold)
TABLE_DRIVEN_COMPILE_S = 5.0
TABLE_DRIVEN_SCHEDULES = ("serial", "levels", "paths", "instance_blocks")


def front_compile_seconds(config: Configuration, plan_of, cuda: bool) -> float | None:
    """Predicted cold seconds of ``config``'s front modules: its plan-specialised serial or instance-blocks
    module from its text (``codegen.specialized.predicted_compile_seconds``: the GPU machine's NVRTC with
    ``cuda``, else the 2-core CPU's), ``TABLE_DRIVEN_COMPILE_S`` for the table-driven thread and lane
    schedules, ``None`` for the tile schedules (not modelled). ``plan_of``: ``order -> plan``."""
    if not config.specialize:
        return TABLE_DRIVEN_COMPILE_S if config.schedule in TABLE_DRIVEN_SCHEDULES else None
    if config.schedule not in ("serial", "instance_blocks"):
        return None
    from newton_branch.codegen import specialized

    plan = plan_of(config.order)
    n_bytes = specialized.text_bytes(plan, getattr(Schedule, config.schedule)(plan))
    return specialized.predicted_compile_seconds(config.schedule, n_bytes, "gpu" if cuda else "cpu-2core")


def quick_configuration(final: Configuration, pool: Iterable[Configuration], plan_of, cached: Callable[[Configuration], bool],
                        cuda: bool) -> tuple[Configuration | None, str]:
    """The configuration that serves the first solves while ``final`` compiles in another process, and why:
    the first of ``pool`` (the fastest first) whose front modules compile within ``QUICK_COMPILE_S``
    (``front_compile_seconds``) or whose modules are in Warp's kernel cache (``cached``). ``None`` where ``final``
    itself compiles within that, or nothing in ``pool`` qualifies: then ``final`` is compiled at once."""
    seconds = front_compile_seconds(final, plan_of, cuda)
    if seconds is not None and seconds <= QUICK_COMPILE_S:
        return None, f"{final.name} compiles in about {seconds:.0f} s (within {QUICK_COMPILE_S:.0f} s): compiled at construction"
    for config in pool:
        if config == final:
            continue
        seconds = front_compile_seconds(config, plan_of, cuda)
        quick = seconds is not None and seconds <= QUICK_COMPILE_S
        if quick or cached(config):
            how = ("its modules are in Warp's kernel cache" if not quick or cached(config)
                   else f"its front modules compile cold in about {seconds:.0f} s (within {QUICK_COMPILE_S:.0f} s)")
            return config, f"{config.name} solves first, the fastest configuration ready in seconds ({how})"
    return None, f"no configuration is ready quicker than {final.name}: compiled at construction"
