"""Named configurations: an elimination plan (or a trajectory's time axis), a GPU schedule, plan-specialised
or not, and a block size.

One spelling serves the benchmarks, the tuner, the tuning cache and the solver report:
``"<order>/<schedule>[+specialize][@<block_dim>]"``, e.g. ``"tree/serial+specialize"``,
``"dense/levels"``, ``"tree/fused+specialize@128"``; a trajectory's frames plan names its time axis in
the first place, ``"cyclic/fused@64"`` (``TIMES``). ``@`` only for the tile schedules, cooperative and
fused, whose block size it names. Pure Python, no Warp.
"""

from __future__ import annotations

from dataclasses import dataclass

from newton_branch.plan.order import TIMES  # noqa: F401 - the frames order's time axes, a trajectory configuration's first field
from newton_branch.schedule.schedule import KINDS, MAX_BLOCK_DIM, SPECIALIZED_KINDS, TILE_KINDS

AUTO = "auto"  # an order, schedule or time left to ``choose``
ORDERS = ("tree", "dense")  # the single-frame plans an application chooses between
FRAMES = "frames"  # the order of every trajectory configuration
TILE_BLOCK_DIMS = (64, 128)  # the block sizes the tuner tries for the tile schedules (paper Fig. 3: 64 and 128)


class ConfigurationFormError(ValueError):
    """A configuration name that is not of the form ``<order>/<schedule>[+specialize][@<block_dim>]``."""


@dataclass(frozen=True)
class Configuration:
    """One (plan, schedule, specialise, block size) choice.

    Attributes:
        order: ``"tree"`` or ``"dense"`` (``ORDERS``), or ``"frames"`` for a trajectory (with ``time``).
        schedule: A ``br.Schedule`` constructor name (``KINDS``).
        specialize: Plan-specialised kernels (``SPECIALIZED_KINDS`` only).
        block_dim: Threads per block of a tile schedule (cooperative, fused), or ``None`` for the
            schedule's default (``schedule.DEFAULT_TILE_BLOCK_DIM``).
        time: A trajectory's time axis (``TIMES``), or ``None`` for a single-frame configuration.
    """

    order: str
    schedule: str
    specialize: bool = False
    block_dim: int | None = None
    time: str | None = None

    def __post_init__(self):
        if self.time is not None:
            if self.order != FRAMES or self.time not in TIMES:
                raise ValueError(f"configuration {self.name!r}: time {self.time!r} on the frames plan; choose one of {', '.join(TIMES)}")
        elif self.order not in ORDERS:
            raise ValueError(f"configuration {self.name!r}: order {self.order!r}; choose one of {', '.join(ORDERS)}")
        if self.schedule not in KINDS:
            raise ValueError(f"configuration {self.name!r}: schedule {self.schedule!r}; choose one of {', '.join(KINDS)}")
        if self.specialize and self.schedule not in SPECIALIZED_KINDS:
            raise ValueError(f"configuration {self.name!r}: +specialize needs one of the schedules {', '.join(SPECIALIZED_KINDS)}")
        if self.block_dim is not None:
            if self.schedule not in TILE_KINDS:
                raise ValueError(f"configuration {self.name!r}: @block_dim applies to the tile schedules {', '.join(TILE_KINDS)} only")
            if isinstance(self.block_dim, bool) or not isinstance(self.block_dim, int) or not 1 <= self.block_dim <= MAX_BLOCK_DIM:
                raise ValueError(f"configuration {self.name!r}: block_dim must be an int in 1..{MAX_BLOCK_DIM}")

    @property
    def name(self) -> str:
        special = "+specialize" if self.specialize else ""
        block = f"@{self.block_dim}" if self.block_dim is not None else ""
        return f"{self.time or self.order}/{self.schedule}{special}{block}"

    def schedule_options(self) -> dict:
        """Keyword arguments of the ``br.Schedule`` constructor (``block_dim`` for the tile schedules)."""
        return {"block_dim": self.block_dim} if self.block_dim is not None else {}

    def solver_options(self) -> dict:
        """``IKOptimizerBranch`` / ``IKSolverBranch`` keywords: ``order``, ``schedule``, ``specialize``
        and, for a tile schedule, ``schedule_options``; a trajectory's (``TrajectoryIKBranch``): ``time``,
        ``schedule``, ``specialize`` where set, ``schedule_options``."""
        if self.time is not None:
            out = {"time": self.time, "schedule": self.schedule, **({"specialize": True} if self.specialize else {})}
        else:
            out = {"order": self.order, "schedule": self.schedule, "specialize": self.specialize}
        if self.block_dim is not None:
            out["schedule_options"] = self.schedule_options()
        return out

    def as_dict(self) -> dict:
        out = {"name": self.name, "order": self.order, "schedule": self.schedule, "specialize": self.specialize,
               "block_dim": self.block_dim}
        return out if self.time is None else {**out, "time": self.time}

    def __str__(self) -> str:
        return self.name


def parse(name: str, *, times: bool = False) -> Configuration:
    """The ``Configuration`` a name spells (see the module docstring); with ``times``, a trajectory's
    (the first field one of ``TIMES``).

    Raises:
        ConfigurationFormError: The name is not of the form.
        ValueError: Its order, time, schedule or block size is not one that exists (named in the message).
    """
    if not isinstance(name, str):
        raise ConfigurationFormError(f"configuration name must be a string such as 'tree/serial+specialize', got {name!r}")
    text, _, block = name.partition("@")
    body, plus, special = text.partition("+")
    order, slash, schedule = body.partition("/")
    if not slash or (plus and special != "specialize"):
        raise ConfigurationFormError(f"configuration {name!r}: spell it <order>/<schedule>[+specialize][@block_dim], e.g. 'tree/serial+specialize'")
    block_dim = None
    if block:
        if not block.isdigit():
            raise ConfigurationFormError(f"configuration {name!r}: @{block} is not a block size (threads per block, e.g. @128)")
        block_dim = int(block)
    if times:
        return Configuration(FRAMES, schedule, bool(plus), block_dim, time=order)
    return Configuration(order, schedule, bool(plus), block_dim)


def candidates(*, cuda: bool) -> list[Configuration]:
    """The tuner's search space: every order x schedule, plain and (where one exists) plan-specialised,
    the tile schedules at each of ``TILE_BLOCK_DIMS`` on CUDA (the CPU runs a block as one thread, so
    the default block size there)."""
    out = []
    for order in ORDERS:
        for schedule in KINDS:
            for special in (False, True) if schedule in SPECIALIZED_KINDS else (False,):
                dims = TILE_BLOCK_DIMS if cuda and schedule in TILE_KINDS else (None,)
                out.extend(Configuration(order, schedule, special, d) for d in dims)
    return out
