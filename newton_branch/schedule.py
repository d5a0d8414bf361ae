"""GPU schedules (paper Sec. III-C): how a plan's fronts are grouped onto workers. Pure Python.

A schedule partitions the fronts into *groups*, each run sequentially by one worker in topological
order (children first for the upward phase, reversed for the downward phase), and orders the groups
into *launches*: groups of one launch are independent. A schedule changes speed only, never the
result. THREAD workers (one thread per instance and group) are built here:

* ``Schedule.serial(plan)``: one group of all fronts in postorder; factor, up and down in one launch.
* ``Schedule.levels(plan)``: one group per front, one launch per level of the front tree.
* ``Schedule.paths(plan)``: one group per heavy path of the front tree; a launch per path height,
  ``O(log n_fronts)`` launches per phase.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Schedule:
    """A partition of a plan's fronts into groups and launches.

    Attributes:
        kind: ``"serial"``, ``"levels"`` or ``"paths"``.
        worker: ``"THREAD"``.
        plan_id: ``id`` of the plan it was built for (checked by ``br.compile``).
        n_fronts: Fronts of that plan.
        groups: Front indices per group, children before parents.
        launches: Group indices per launch of the upward phase (a contiguous run each), in order; the
            downward phase runs them in reverse.
        fused: Whether factor, up and down run in one launch (serial).
    """

    kind: str
    worker: str
    plan_id: int
    n_fronts: int
    groups: tuple[tuple[int, ...], ...]
    launches: tuple[tuple[int, ...], ...]
    fused: bool = False

    def __post_init__(self):
        for launch in self.launches:  # the kernels address a launch's groups as one contiguous run
            if list(launch) != list(range(launch[0], launch[0] + len(launch))):
                raise ValueError(f"Schedule {self.kind}: launch groups {launch} are not contiguous")
        covered = sorted(f for g in self.groups for f in g)
        if covered != list(range(self.n_fronts)):
            raise ValueError(f"Schedule {self.kind}: groups do not partition the {self.n_fronts} fronts")

    @property
    def n_launches(self) -> int:
        """Kernel launches per factor + solve (excluding linearization)."""
        return 1 if self.fused else 2 * len(self.launches)

    def describe(self) -> str:
        return f"{self.kind} ({self.worker}): {len(self.groups)} groups, {self.n_launches} launches per solve"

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
