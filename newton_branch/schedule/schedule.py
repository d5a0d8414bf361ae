"""GPU schedules (paper Sec. III-C): how a plan's fronts are grouped onto workers. Pure Python.

A schedule partitions the fronts into *groups*, each run by one worker in topological order (children first
upward, reversed downward), and orders the groups into *launches* of independent groups; it changes speed only,
never the result. Workers: THREAD (a thread per instance and group), LANES (a cooperative block per ``k``
instances), BLOCK (a block per instance and group, the front's operators on shared-memory tiles).

* ``serial``: one group of all fronts in postorder, one launch; ``levels``: a group per front, a launch per level;
* ``paths``: a group per heavy path of the front tree, a launch per path height (``O(log n_fronts)``);
* ``instance_blocks(k=)``: a block per ``k`` instances, lane ``i`` runs front ``i // k`` of the level for
  instance ``i % k``, a barrier per level, one launch;
* ``cooperative``: per level a gather launch, then a tile launch per front class; ``fused``: a group per
  single-child chain of fronts walked by one block, chains of equal height in one launch. BLOCK tiles:
  ``tiles.tile_layout`` says per class and budget whether the plain or a *split* factor fits.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from .tiles import TileLayout, tile_layout

KINDS = ("serial", "levels", "paths", "instance_blocks", "cooperative", "fused")  # the Schedule constructors, by name
SPECIALIZED_KINDS = ("serial", "instance_blocks", "cooperative", "fused")  # with a plan-specialised variant (br.compile(specialize=True))
TILE_KINDS = ("cooperative", "fused")  # BLOCK workers: fronts on tiles in shared memory
# Threads per block of every THREAD front kernel (table-driven in codegen.thread, plan-specialised in
# codegen.specialized): one warp per SM sub-partition (docs/decisions.md, "The front kernels' block size").
FRONT_BLOCK_DIM = 128
STORAGE = "global memory, instance-minor (word-major): work[i, w] at w * B + i"  # every schedule's workspace
MAX_BLOCK_DIM = 1024  # threads per block on every CUDA device (and Warp's CPU block limit)
DEFAULT_INSTANCES_PER_BLOCK = 32  # one warp per front slot: the lanes of a warp run one front, no divergence
DEFAULT_TILE_BLOCK_DIM = 64  # threads of a BLOCK worker's block (one per instance and group)
CPU_TILE_ARENA_BYTES = 256 * 1024  # Warp's CPU shared-memory arena per block (WP_MAX_CPU_SHARED); beyond it the process dies


class Worker(str, Enum):
    """What runs one group of fronts: a thread (THREAD: serial, levels, paths), a cooperative block of
    lanes per ``k`` instances (LANES: instance_blocks), or a block on shared-memory tiles (BLOCK:
    cooperative, fused). Compares and prints as its name (``Worker.LANES == "LANES"``)."""

    THREAD = "THREAD"
    LANES = "LANES"
    BLOCK = "BLOCK"

    __str__ = str.__str__
    __format__ = str.__format__


@dataclass(frozen=True)
class Schedule:
    """A partition of a plan's fronts into groups and launches.

    Attributes:
        kind: A constructor's name (``KINDS``); worker: its ``Worker`` (a name is converted).
        plan_id: ``id`` of the plan it was built for (checked by ``br.compile``); n_fronts: that plan's fronts.
        groups: Front indices per group, children before parents.
        launches: Group indices per launch of the upward phase (a contiguous run each); downward in reverse.
        one_launch: Whether factor, up and down run in one launch (serial, instance_blocks).
        k: Instances per cooperative block (LANES), else 1; threads: threads per block of a BLOCK worker, else 1.
        tile_keys: BLOCK: per group, the tile kernel it runs (cooperative: the front's ``(n_e, n_s)``; fused:
            ``"chains"``); the groups of one launch with equal keys are contiguous, one tile launch each.
        front_shapes: BLOCK: ``(n_e, n_s)`` of every front.
    """

    kind: str
    worker: Worker
    plan_id: int
    n_fronts: int
    groups: tuple[tuple[int, ...], ...]
    launches: tuple[tuple[int, ...], ...]
    one_launch: bool = False
    k: int = 1
    threads: int = 1
    tile_keys: tuple = ()
    front_shapes: tuple[tuple[int, int], ...] = ()

    def __post_init__(self):
        object.__setattr__(self, "worker", Worker(self.worker))  # "LANES" or Worker.LANES; anything else raises
        for launch in self.launches:  # the kernels address a launch's groups as one contiguous run
            if list(launch) != list(range(launch[0], launch[0] + len(launch))):
                raise ValueError(f"Schedule {self.kind}: launch groups {launch} are not contiguous")
        covered = sorted(f for g in self.groups for f in g)
        if covered != list(range(self.n_fronts)):
            raise ValueError(f"Schedule {self.kind}: groups do not partition the {self.n_fronts} fronts")

    @property
    def lanes_per_instance(self) -> int:
        """Threads that work on one instance at once: the widest launch (LANES: the widest level)."""
        return max(len(launch) for launch in self.launches)

    @property
    def block_dim(self) -> int | None:
        """Threads per cooperative block (LANES: ``k`` x lanes per instance; BLOCK: its tile threads);
        None for THREAD workers."""
        if self.worker is Worker.LANES:
            return self.k * self.lanes_per_instance
        return self.threads if self.worker is Worker.BLOCK else None

    def tile_runs(self, launch: tuple[int, ...]) -> list[tuple[object, int, int]]:
        """BLOCK: the tile launches of one launch's upward phase, ``(key, first group, groups)`` each."""
        runs = []
        for g in launch:
            if runs and runs[-1][0] == self.tile_keys[g]:
                runs[-1][2] += 1
            else:
                runs.append([self.tile_keys[g], g, 1])
        return [tuple(r) for r in runs]

    @property
    def n_launches(self) -> int:
        """Kernel launches per factor + solve (excluding linearization). BLOCK: per launch a gather,
        one tile launch per kernel key and a downward launch."""
        if self.worker is Worker.BLOCK:
            return sum(2 + len(self.tile_runs(launch)) for launch in self.launches)
        return 1 if self.one_launch else 2 * len(self.launches)

    def tile_layouts(self, budget: int) -> dict[tuple[int, int], TileLayout]:
        """BLOCK: the ``TileLayout`` of every front class under ``budget`` bytes per block (see
        ``tile_layout``; raises ``ValueError`` for a class that fits in no way)."""
        return {shape: tile_layout(*shape, budget) for shape in sorted(set(self.front_shapes))}

    def report(self, cpu: bool = False, shared_memory_budget: int | None = None) -> dict:
        """What the schedule launches, stated before any launch: launches per solve (factor + solve,
        linearization excluded), threads per instance, instances per block (LANES), threads per block
        (``cpu``: Warp's CPU backend runs one thread per block; a LANES block is one task running its
        lanes in order), shared memory per block (BLOCK: the widest class under
        ``shared_memory_budget``, default Warp's CPU arena, with the classes that run split) and where
        the workspace lives."""
        tiles = self.worker is Worker.BLOCK
        layouts = self.tile_layouts(shared_memory_budget or CPU_TILE_ARENA_BYTES) if tiles else {}
        return {
            "schedule": self.kind,
            "worker": self.worker,
            "groups": len(self.groups),
            "launches_per_solve": self.n_launches,
            # THREAD: one thread per (instance, group), a launch runs its groups side by side; LANES: a
            # lane per front of the widest level, k instances per block; BLOCK: a block per (instance, group)
            "threads_per_instance": self.lanes_per_instance * (1 if cpu or not tiles else self.threads),
            "instances_per_block": self.k if self.worker is Worker.LANES else (1 if tiles else None),
            "block_dim": 1 if cpu else (self.block_dim or FRONT_BLOCK_DIM),
            "shared_memory_bytes_per_block": max((lay.bytes for lay in layouts.values()), default=0),
            "split_classes": [f"({lay.n_e}; {lay.n_s})" for lay in layouts.values() if lay.split],
            "storage": STORAGE if not tiles else STORAGE + "; each front's D | G | C and [h; c] on shared-memory tiles while it runs",
        }

    def describe(self) -> str:
        blocks = f", {self.k} instances x {self.lanes_per_instance} lanes per block" if self.worker is Worker.LANES else ""
        blocks = f", {self.threads} threads per block and group" if self.worker is Worker.BLOCK else blocks
        return f"{self.kind} ({self.worker}): {len(self.groups)} groups, {self.n_launches} launches per solve{blocks}"

    @staticmethod
    def serial(plan) -> Schedule:
        """One thread per instance runs every front in postorder; one launch per solve."""
        return Schedule("serial", Worker.THREAD, id(plan), len(plan.fronts), (tuple(range(len(plan.fronts))),), ((0,),), one_launch=True)

    @staticmethod
    def levels(plan) -> Schedule:
        """One thread per (instance, front); one launch per level and phase."""
        groups, launches = [], []
        for level in plan.levels:
            launches.append(tuple(range(len(groups), len(groups) + len(level))))
            groups.extend((f,) for f in level)
        return Schedule("levels", Worker.THREAD, id(plan), len(plan.fronts), tuple(groups), tuple(launches))

    @staticmethod
    def paths(plan) -> Schedule:
        """One thread per heavy path; paths of equal height share a launch."""
        n = len(plan.fronts)
        size = [1] * n
        for f in plan.fronts:  # children come before parents
            if f.parent >= 0:
                size[f.parent] += size[f.index]
        heavy = [-1] * n
        for f in plan.fronts:
            p = f.parent
            if p >= 0 and (heavy[p] < 0 or size[f.index] > size[heavy[p]]):
                heavy[p] = f.index
        # A path starts at every front that is not its parent's heavy child, and runs down heavy children.
        paths = []
        path_of = [-1] * n
        for f in reversed(plan.fronts):
            if f.parent >= 0 and heavy[f.parent] == f.index:
                continue
            chain, g = [], f.index
            while g >= 0:
                chain.append(g)
                g = heavy[g]
            for g in chain:
                path_of[g] = len(paths)
            paths.append(tuple(reversed(chain)))  # bottom-up: children first
        height = [0] * len(paths)
        # A light child tops its path, whose members all come before it: its height is final here.
        for f in plan.fronts:
            p = f.parent
            if p >= 0 and path_of[p] != path_of[f.index]:
                height[path_of[p]] = max(height[path_of[p]], height[path_of[f.index]] + 1)
        # Number the paths launch by launch, so that each launch is a contiguous run of groups.
        order = sorted(range(len(paths)), key=lambda k: (height[k], k))
        groups = tuple(paths[k] for k in order)
        launches, start = [], 0
        for h in range(max(height, default=-1) + 1):
            count = sum(1 for k in order if height[k] == h)
            launches.append(tuple(range(start, start + count)))
            start += count
        return Schedule("paths", Worker.THREAD, id(plan), n, groups, tuple(launches))

    @staticmethod
    def instance_blocks(plan, k: int | None = None) -> Schedule:
        """One cooperative block per ``k`` consecutive instances, one lane per (front of the widest
        level, instance): ``k x width`` threads per block; each level is published to the block by a
        barrier, so a whole solve is one launch.

        Args:
            k: Instances per block; default 32 (a warp per front slot), fewer where the plan's widest
                level would exceed 1024 threads per block.

        Raises:
            ValueError: If ``k`` is not a positive integer or ``k x width`` exceeds 1024.
        """
        levels = Schedule.levels(plan)
        width = levels.lanes_per_instance
        if width > MAX_BLOCK_DIM:
            raise ValueError(f"Schedule.instance_blocks: the plan's widest level has {width} fronts, more than the "
                             f"{MAX_BLOCK_DIM} threads of a block; use Schedule.levels or Schedule.paths")
        if k is None:
            k = max(1, min(DEFAULT_INSTANCES_PER_BLOCK, MAX_BLOCK_DIM // width))
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise ValueError(f"Schedule.instance_blocks: k={k!r}; k (instances per block) must be a positive integer")
        if k * width > MAX_BLOCK_DIM:
            raise ValueError(
                f"Schedule.instance_blocks: k={k} instances x {width} lanes (the plan's widest level) = {k * width} "
                f"threads per block, more than {MAX_BLOCK_DIM}; use k <= {max(1, MAX_BLOCK_DIM // width)}"
            )
        return Schedule("instance_blocks", Worker.LANES, id(plan), len(plan.fronts), levels.groups, levels.launches, one_launch=True, k=k)

    @staticmethod
    def cooperative(plan, block_dim: int = DEFAULT_TILE_BLOCK_DIM) -> Schedule:
        """Per level one gather launch assembling its fronts (eq. 3), then one tile launch per front
        class in the level: a block of ``block_dim`` threads per (instance, front) factors the front in
        shared memory and sweeps it up; the downward sweep runs one launch per level.

        Raises:
            ValueError: If ``block_dim`` is not an int in 1..1024.
        """
        _check_threads("cooperative", block_dim)
        shape = [(f.n_e, f.n_s) for f in plan.fronts]
        groups, launches = [], []
        for level in plan.levels:
            launches.append(tuple(range(len(groups), len(groups) + len(level))))
            groups.extend((f,) for f in sorted(level, key=lambda f: (shape[f], f)))  # a class's fronts contiguous
        return Schedule("cooperative", Worker.BLOCK, id(plan), len(plan.fronts), tuple(groups), tuple(launches),
                        threads=block_dim, tile_keys=tuple(shape[g[0]] for g in groups), front_shapes=tuple(shape))

    @staticmethod
    def fused(plan, block_dim: int = DEFAULT_TILE_BLOCK_DIM) -> Schedule:
        """One group per maximal single-child chain of fronts (a front continues the chain of its only
        child), run by one block of ``block_dim`` threads per instance as a loop over its links; each
        link adds the previous link's message, then factors and sweeps up on tiles. Chains of equal
        height (1 + the highest chain below) share a launch (one tile launch), with a gather launch
        before it for every source except the in-chain messages.

        Raises:
            ValueError: If ``block_dim`` is not an int in 1..1024.
        """
        _check_threads("fused", block_dim)
        n = len(plan.fronts)
        children = [[] for _ in range(n)]
        for f in plan.fronts:
            if f.parent >= 0:
                children[f.parent].append(f.index)
        chain_of, chains = [-1] * n, []
        for f in plan.fronts:  # children first
            if len(children[f.index]) == 1:
                chain_of[f.index] = chain_of[children[f.index][0]]
                chains[chain_of[f.index]].append(f.index)
            else:
                chain_of[f.index] = len(chains)
                chains.append([f.index])
        height = [0] * len(chains)
        for c, chain in enumerate(chains):  # a chain's children chains hang off its bottom front, and come first
            height[c] = 1 + max((height[chain_of[k]] for k in children[chain[0]]), default=-1)
        shape = [(f.n_e, f.n_s) for f in plan.fronts]
        order = sorted(range(len(chains)), key=lambda c: (height[c], c))
        groups = tuple(tuple(chains[c]) for c in order)
        launches, start = [], 0
        for h in range(max(height, default=-1) + 1):
            count = sum(1 for c in order if height[c] == h)
            launches.append(tuple(range(start, start + count)))
            start += count
        return Schedule("fused", Worker.BLOCK, id(plan), n, groups, tuple(launches), threads=block_dim,
                        tile_keys=("chains",) * len(groups), front_shapes=tuple(shape))


def _check_threads(kind: str, block_dim) -> None:
    if isinstance(block_dim, bool) or not isinstance(block_dim, int) or not 1 <= block_dim <= MAX_BLOCK_DIM:
        raise ValueError(f"Schedule.{kind}: block_dim={block_dim!r}; threads per block must be an int in 1..{MAX_BLOCK_DIM}")
