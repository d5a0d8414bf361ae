"""GPU schedules (paper Sec. III-C): how a plan's fronts are grouped onto workers. Pure Python.

A schedule partitions the fronts into *groups*, each run sequentially by one worker in topological
order (children first for the upward phase, reversed for the downward phase), and orders the groups
into *launches*: groups of one launch are independent. A schedule changes speed only, never the
result. THREAD workers (one thread per instance and group) and LANES workers (a cooperative block of
threads per k instances) are built here:

* ``Schedule.serial(plan)``: one group of all fronts in postorder; factor, up and down in one launch.
* ``Schedule.levels(plan)``: one group per front, one launch per level of the front tree.
* ``Schedule.paths(plan)``: one group per heavy path of the front tree; a launch per path height,
  ``O(log n_fronts)`` launches per phase.
* ``Schedule.instance_blocks(plan, k=)``: one cooperative block per ``k`` consecutive instances; lane
  ``i`` runs front ``i // k`` of the current level for instance ``i % k``, and a block barrier
  publishes each level, so factor, up and down are one launch.
"""

from __future__ import annotations

from dataclasses import dataclass

KINDS = ("serial", "levels", "paths", "instance_blocks")  # the Schedule constructors, by name
SPECIALIZED_KINDS = ("serial", "instance_blocks")  # those with a plan-specialised variant (br.compile(specialize=True))
# Threads per block of every THREAD front kernel (table-driven in codegen.fronts, plan-specialised in
# codegen.specialized). A front kernel is one long serial chain per thread, bound by instruction issue:
# 128 threads are one warp per SM sub-partition, so up to 132 x 128 threads (H100) no two warps share a
# scheduler, where Warp's default 256 puts two on each and halves every thread's speed at small batches.
FRONT_BLOCK_DIM = 128
STORAGE = "global memory, instance-minor (word-major): work[i, w] at w * B + i"  # every schedule's workspace
MAX_BLOCK_DIM = 1024  # threads per block on every CUDA device (and Warp's CPU block limit)
DEFAULT_INSTANCES_PER_BLOCK = 32  # one warp per front slot: the lanes of a warp run one front, no divergence


@dataclass(frozen=True)
class Schedule:
    """A partition of a plan's fronts into groups and launches.

    Attributes:
        kind: ``"serial"``, ``"levels"``, ``"paths"`` or ``"instance_blocks"``.
        worker: ``"THREAD"`` or ``"LANES"``.
        plan_id: ``id`` of the plan it was built for (checked by ``br.compile``).
        n_fronts: Fronts of that plan.
        groups: Front indices per group, children before parents.
        launches: Group indices per launch of the upward phase (a contiguous run each), in order; the
            downward phase runs them in reverse.
        fused: Whether factor, up and down run in one launch (serial, instance_blocks).
        k: Instances per cooperative block (LANES); 1 for THREAD workers.
    """

    kind: str
    worker: str
    plan_id: int
    n_fronts: int
    groups: tuple[tuple[int, ...], ...]
    launches: tuple[tuple[int, ...], ...]
    fused: bool = False
    k: int = 1

    def __post_init__(self):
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
        """Threads per cooperative block (LANES: ``k`` x lanes per instance); None for THREAD workers."""
        return self.k * self.lanes_per_instance if self.worker == "LANES" else None

    @property
    def n_launches(self) -> int:
        """Kernel launches per factor + solve (excluding linearization)."""
        return 1 if self.fused else 2 * len(self.launches)

    def report(self, cpu: bool = False) -> dict:
        """What the schedule launches, stated before any launch: launches per solve (factor + solve,
        linearization excluded), threads per instance, instances per block (LANES), threads per block
        (``cpu``: Warp's CPU backend runs one thread per block; a LANES block is one task running its
        lanes in order), shared memory per block and where the workspace lives."""
        return {
            "schedule": self.kind,
            "worker": self.worker,
            "groups": len(self.groups),
            "launches_per_solve": self.n_launches,
            # THREAD: one thread per (instance, group), a launch runs its groups side by side; LANES: a
            # lane per front of the widest level, k instances per block
            "threads_per_instance": self.lanes_per_instance,
            "instances_per_block": self.k if self.worker == "LANES" else None,
            "block_dim": 1 if cpu else (self.block_dim or FRONT_BLOCK_DIM),
            "shared_memory_bytes_per_block": 0,
            "storage": STORAGE,
        }

    def describe(self) -> str:
        blocks = f", {self.k} instances x {self.lanes_per_instance} lanes per block" if self.worker == "LANES" else ""
        return f"{self.kind} ({self.worker}): {len(self.groups)} groups, {self.n_launches} launches per solve{blocks}"

    @staticmethod
    def serial(plan) -> "Schedule":
        """One thread per instance runs every front in postorder; one launch per solve."""
        return Schedule("serial", "THREAD", id(plan), len(plan.fronts), (tuple(range(len(plan.fronts))),), ((0,),), fused=True)

    @staticmethod
    def levels(plan) -> "Schedule":
        """One thread per (instance, front); one launch per level and phase."""
        groups, launches = [], []
        for level in plan.levels:
            launches.append(tuple(range(len(groups), len(groups) + len(level))))
            groups.extend((f,) for f in level)
        return Schedule("levels", "THREAD", id(plan), len(plan.fronts), tuple(groups), tuple(launches))

    @staticmethod
    def paths(plan) -> "Schedule":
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
        return Schedule("paths", "THREAD", id(plan), n, groups, tuple(launches))

    @staticmethod
    def instance_blocks(plan, k: int | None = None) -> "Schedule":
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
        return Schedule("instance_blocks", "LANES", id(plan), len(plan.fronts), levels.groups, levels.launches, fused=True, k=k)
