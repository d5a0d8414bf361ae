"""The compile bound: which configurations ``"auto"`` and the tuner leave out because they compile too long
on a device (``slow_to_compile``, ``COMPILE_BUDGET_S``), and the IK rule where nothing else speaks
(``default_configuration``). Reasons and measurements: docs/decisions.md."""

from __future__ import annotations

import warp as wp

from newton_branch.schedule import Schedule

from .configs import Configuration

SPECIALIZE_MAX_DOFS = 32  # on the CPU, above this the plan-specialised serial module takes minutes to compile cold


def default_configuration(n_dofs: int, n_batch: int, device=None) -> tuple[str, str, bool]:
    """``(order, schedule, specialize)`` where neither the tuning cache nor the cost model speaks: the tree
    plan under the plan-specialised serial schedule on CUDA and, on the CPU, up to ``SPECIALIZE_MAX_DOFS``
    solved dofs; above that on the CPU the plan-specialised instance-blocks schedule (measurements:
    docs/decisions.md, "The default configuration")."""
    del n_batch  # one rule for every batch measured so far
    if n_dofs <= SPECIALIZE_MAX_DOFS or wp.get_device(device).is_cuda:
        return "tree", "serial", True
    return "tree", "instance_blocks", True


COMPILE_BUDGET_S = 30.0  # cold NVRTC seconds a configuration "auto" and the tuner may choose may take
# of which the modules every IK configuration adds besides its front kernels (linearize, evaluate, the
# optimizer's, row tables, ...): docs/decisions.md, "The compile bound"
LIBRARY_COMPILE_S = 8.0
# the dense plan's one n x n front as a register matrix in a plan-specialised serial or instance-blocks
# kernel compiles in about n^3 (docs/decisions.md, "The compile bound")
DENSE_REGISTER_FRONT_MAX_DOFS = 16


def slow_to_compile(config: Configuration, n_dofs: int, cuda: bool, plan_of=None) -> str | None:
    """Why ``config`` is left out of ``"auto"`` and of the tuner's candidates on this device, or ``None``.

    * Above ``SPECIALIZE_MAX_DOFS`` solved dofs: on the CPU the plan-specialised serial schedule (one
      straight-line kernel per plan) takes minutes to compile cold (see ``default_configuration``); on
      either device the dense plan's plan-specialised serial and instance-blocks kernels hold its one
      ``n x n`` front in registers as straight-line code (docs/decisions.md, "The compile bound").
    * On CUDA, the dense plan's plan-specialised serial and instance-blocks kernels above
      ``DENSE_REGISTER_FRONT_MAX_DOFS`` (their compile grows about as the front's size cubed).
    * On CUDA, with ``plan_of`` (``order -> plan`` of the problem): a plan-specialised serial or
      instance-blocks module whose predicted cold NVRTC compile (``codegen.specialized.text_bytes`` and
      ``predicted_compile_seconds``) plus ``LIBRARY_COMPILE_S``
      exceeds ``COMPILE_BUDGET_S``.
    """
    if config.specialize and n_dofs > SPECIALIZE_MAX_DOFS:
        if config.order == "dense" and config.schedule in ("serial", "instance_blocks"):
            return f"dense plan, plan-specialised {config.schedule} above {SPECIALIZE_MAX_DOFS} dofs: one {n_dofs} x {n_dofs} register front, compiles for many minutes"
        if not cuda and config.schedule == "serial":
            return f"plan-specialised serial above {SPECIALIZE_MAX_DOFS} dofs on the CPU: minutes of cold compile"
    if cuda and config.specialize and config.order == "dense" and config.schedule in ("serial", "instance_blocks") \
            and n_dofs > DENSE_REGISTER_FRONT_MAX_DOFS:
        return (f"dense plan, plan-specialised {config.schedule} above {DENSE_REGISTER_FRONT_MAX_DOFS} dofs on CUDA: one {n_dofs} x {n_dofs} "
                f"register front, over {COMPILE_BUDGET_S:.0f} s of cold NVRTC compile (43 s at 18 dofs)")
    if cuda and plan_of is not None and config.specialize and config.schedule in ("serial", "instance_blocks"):
        from newton_branch.codegen import specialized

        plan = plan_of(config.order)
        n_bytes = specialized.text_bytes(plan, getattr(Schedule, config.schedule)(plan))
        seconds = specialized.predicted_compile_seconds(config.schedule, n_bytes)
        if seconds + LIBRARY_COMPILE_S > COMPILE_BUDGET_S:
            return (f"plan-specialised {config.schedule}: {n_bytes / 1024:.0f} KB of generated text, about {seconds:.0f} s of cold NVRTC "
                    f"compile predicted (with the other modules, over {COMPILE_BUDGET_S:.0f} s)")
    return None
