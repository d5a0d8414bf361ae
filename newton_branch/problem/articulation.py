"""Articulation topology: a rooted forest of bodies, each with a joint of width 0..6.

This module is pure Python (no Warp): the planner reads it. ``Articulation.from_newton`` reads a
``newton.Model`` by duck typing (``.numpy()`` on its arrays), so Newton is not imported either.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field

# Newton's ``JointType`` values (newton/_src/sim/enums.py, Newton 1.8.0).
NEWTON_JOINT_TYPES = {
    0: "prismatic",
    1: "revolute",
    2: "ball",
    3: "fixed",
    4: "free",
    5: "distance",
    6: "d6",
    7: "rod",
}


@dataclass(frozen=True)
class Articulation:
    """Topology of a rooted forest of bodies (paper Sec. III-A).

    Body ``b`` has parent ``parent[b]`` (``-1``: the world) and a joint of width ``dof_width[b]`` in 0..6 (0: fixed,
    6: free root). The unknowns are the joint tangents ``u_b``; every body's twist is ``x_b = X_b x_pa(b) + S_b u_b``.

    Attributes:
        parent: Parent body index per body, ``-1`` for a root attached to the world.
        dof_width: Joint width ``d_b`` per body.
        body_names: One label per body (Newton's ``body_label`` for ``from_newton``).
        joint_names: Label of each body's joint.
        joint_types: Joint type of each body's joint, e.g. ``"revolute"``, ``"free"``, ``"fixed"``.
        dof_start: Offset of ``u_b`` in the tangent (dof) vector per body (Newton's ``joint_qd`` order for
            ``from_newton``; ``n_dofs`` entries).
    """

    parent: tuple[int, ...]
    dof_width: tuple[int, ...]
    body_names: tuple[str, ...] = ()
    joint_names: tuple[str, ...] = ()
    joint_types: tuple[str, ...] = ()
    dof_start: tuple[int, ...] = ()
    _derived: dict = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        n = len(self.parent)
        parent = tuple(int(p) for p in self.parent)
        width = tuple(int(d) for d in self.dof_width)
        if len(width) != n:
            raise ValueError(f"Articulation: {n} parents but {len(width)} joint widths; give one per body")
        if n == 0:
            raise ValueError("Articulation: no bodies")
        names = tuple(self.body_names) or tuple(f"body{b}" for b in range(n))
        jnames = tuple(self.joint_names) or tuple(f"joint{b}" for b in range(n))
        jtypes = tuple(self.joint_types) or tuple(_default_joint_type(d) for d in width)
        for label, seq in (("body_names", names), ("joint_names", jnames), ("joint_types", jtypes)):
            if len(seq) != n:
                raise ValueError(f"Articulation: {label} has {len(seq)} entries for {n} bodies")
        for b, (p, d) in enumerate(zip(parent, width)):
            if not -1 <= p < n or p == b:
                raise ValueError(f"Articulation: body {names[b]!r} has parent {p}; expected -1 (world) or another body in 0..{n - 1}")
            if not 0 <= d <= 6:
                raise ValueError(f"Articulation: joint {jnames[b]!r} of body {names[b]!r} has width {d}; joint widths are 0..6")
        if self.dof_start:
            starts = tuple(int(s) for s in self.dof_start)
            if len(starts) != n:
                raise ValueError(f"Articulation: dof_start has {len(starts)} entries for {n} bodies")
            covered = sorted((s, s + d) for s, d in zip(starts, width) if d)
            pos = 0
            for lo, hi in covered:
                if lo != pos:
                    raise ValueError("Articulation: dof_start does not tile the dof vector (overlap or gap)")
                pos = hi
        else:
            starts, acc = [], 0
            for d in width:
                starts.append(acc)
                acc += d
            starts = tuple(starts)
        object.__setattr__(self, "parent", parent)
        object.__setattr__(self, "dof_width", width)
        object.__setattr__(self, "body_names", names)
        object.__setattr__(self, "joint_names", jnames)
        object.__setattr__(self, "joint_types", jtypes)
        object.__setattr__(self, "dof_start", starts)
        object.__setattr__(self, "_derived", _derive(parent, names))

    # -- derived topology -------------------------------------------------------------------------
    @property
    def n_bodies(self) -> int:
        return len(self.parent)

    @property
    def n_dofs(self) -> int:
        return sum(self.dof_width)

    @property
    def children(self) -> tuple[tuple[int, ...], ...]:
        """Children of each body, in body-index order."""
        return self._derived["children"]

    @property
    def roots(self) -> tuple[int, ...]:
        return self._derived["roots"]

    @property
    def postorder(self) -> tuple[int, ...]:
        """All bodies, children before parents (depth-first, heaviest subtree first, then by index)."""
        return self._derived["postorder"]

    @property
    def depth(self) -> tuple[int, ...]:
        """Number of bodies on the path from the world to each body (roots: 1)."""
        return self._derived["depth"]

    @property
    def free_roots(self) -> tuple[int, ...]:
        return tuple(b for b in self.roots if self.dof_width[b] == 6)

    @property
    def dof_body(self) -> tuple[tuple[int, int], ...]:
        """For every dof of the dof vector, ``(body, column within u_body)``."""
        if "dof_body" not in self._derived:
            table = [None] * self.n_dofs
            for b, (s, d) in enumerate(zip(self.dof_start, self.dof_width)):
                for j in range(d):
                    table[s + j] = (b, j)
            self._derived["dof_body"] = tuple(table)
        return self._derived["dof_body"]

    def body_index(self, key) -> int:
        """Index of a body given its index, full label, or unique last path component of its label."""
        if isinstance(key, bool):
            raise TypeError("body selector must be an int or a str, not bool")
        if isinstance(key, int):
            if not -self.n_bodies <= key < self.n_bodies:
                raise IndexError(f"body index {key} out of range for an articulation of {self.n_bodies} bodies")
            return key % self.n_bodies
        if isinstance(key, str):
            lookup = self._derived["name_lookup"]
            if key in lookup:
                hit = lookup[key]
                if hit < 0:
                    raise ValueError(f"body name {key!r} is ambiguous; use the full label")
                return hit
            close = difflib.get_close_matches(key, list(lookup), n=3)
            hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
            raise ValueError(f"no body named {key!r} in this articulation{hint}")
        raise TypeError(f"body selector must be an int or a str, not {type(key).__name__}")

    def short_name(self, b: int) -> str:
        return self.body_names[b].rsplit("/", 1)[-1]

    # -- construction from Newton -----------------------------------------------------------------
    @classmethod
    def from_newton(cls, model) -> Articulation:
        """Topology of a ``newton.Model`` (bodies, tree joints, joint widths; no numbers).

        Every body must be the child of exactly one tree joint. A joint that names as child a body
        that already has a tree joint closes a kinematic loop and is rejected.

        Raises:
            NotImplementedError: For a loop-closing joint (named in the message).
            ValueError: For a body without a joint.
        """
        n_bodies = int(model.body_count)
        n_joints = int(model.joint_count)
        jparent = _host(model.joint_parent)
        jchild = _host(model.joint_child)
        jtype = _host(model.joint_type)
        qd_start = _host(model.joint_qd_start)
        jart = _host(model.joint_articulation) if getattr(model, "joint_articulation", None) is not None else [0] * n_joints
        body_labels = list(getattr(model, "body_label", None) or getattr(model, "body_key", None) or [])
        joint_labels = list(getattr(model, "joint_label", None) or getattr(model, "joint_key", None) or [])
        if len(body_labels) != n_bodies:
            body_labels = [f"body{b}" for b in range(n_bodies)]
        if len(joint_labels) != n_joints:
            joint_labels = [f"joint{j}" for j in range(n_joints)]

        # Tree joints first (articulated ones), so that a loop closure is the one that comes second.
        order = sorted(range(n_joints), key=lambda j: (int(jart[j]) < 0, j))
        body_joint = [-1] * n_bodies
        for j in order:
            c = int(jchild[j])
            if c < 0:
                continue
            if body_joint[c] >= 0:
                raise NotImplementedError(
                    f"joint {joint_labels[j]!r} closes a kinematic loop: body {body_labels[c]!r} already has "
                    f"joint {joint_labels[body_joint[c]]!r}; newton-branch supports trees only (remove the joint "
                    f"or model it as a residual term)"
                )
            body_joint[c] = j
        missing = [body_labels[b] for b in range(n_bodies) if body_joint[b] < 0]
        if missing:
            raise ValueError(f"bodies without a joint: {', '.join(missing[:5])}; every body needs a joint (a free joint for a floating body)")
        parent = [int(jparent[body_joint[b]]) for b in range(n_bodies)]
        width = [int(qd_start[body_joint[b] + 1]) - int(qd_start[body_joint[b]]) for b in range(n_bodies)]
        starts = [int(qd_start[body_joint[b]]) for b in range(n_bodies)]
        types = [NEWTON_JOINT_TYPES.get(int(jtype[body_joint[b]]), f"type{int(jtype[body_joint[b]])}") for b in range(n_bodies)]
        _check_acyclic(parent, body_labels)
        return cls(
            parent=tuple(parent),
            dof_width=tuple(width),
            body_names=tuple(body_labels),
            joint_names=tuple(joint_labels[body_joint[b]] for b in range(n_bodies)),
            joint_types=tuple(types),
            dof_start=tuple(starts),
        )


def _default_joint_type(d: int) -> str:
    return {0: "fixed", 1: "revolute", 3: "ball", 6: "free"}.get(d, "d6")


def _host(array):
    return array.numpy().tolist() if hasattr(array, "numpy") else list(array)


def _check_acyclic(parent, names):
    n = len(parent)
    state = [0] * n
    for b in range(n):
        path = []
        v = b
        while v >= 0 and state[v] == 0:
            state[v] = 1
            path.append(v)
            v = parent[v]
        if v >= 0 and state[v] == 1:
            raise NotImplementedError(f"the parents of body {names[v]!r} form a cycle; newton-branch supports trees only")
        for p in path:
            state[p] = 2


def _derive(parent, names) -> dict:
    n = len(parent)
    _check_acyclic(parent, names)
    children = [[] for _ in range(n)]
    roots = []
    for b, p in enumerate(parent):
        (children[p] if p >= 0 else roots).append(b)
    # Postorder with the heaviest subtree first (ties by index): under a tree order over several
    # frames this keeps the fewest twist messages pending at once (the narrowest separators).
    size = [1] * n
    for b in _plain_postorder(roots, children):
        for c in children[b]:
            size[b] += size[c]
    post = _plain_postorder(roots, [sorted(c, key=lambda k: (-size[k], k)) for c in children])
    depth = [0] * n
    for b in reversed(post):
        depth[b] = 1 + (depth[parent[b]] if parent[b] >= 0 else 0)
    lookup = {}
    for b, name in enumerate(names):
        lookup[name] = b
    for b, name in enumerate(names):
        short = name.rsplit("/", 1)[-1]
        if short not in lookup:
            lookup[short] = b
        elif lookup[short] != b and names[lookup[short]] != short:
            lookup[short] = -1
    return {
        "children": tuple(tuple(c) for c in children),
        "roots": tuple(roots),
        "postorder": tuple(post),
        "depth": tuple(depth),
        "name_lookup": lookup,
    }


def _plain_postorder(roots, children):
    out, stack = [], [(r, 0) for r in reversed(roots)]
    while stack:
        b, i = stack.pop()
        if i < len(children[b]):
            stack.append((b, i + 1))
            stack.append((children[b][i], 0))
        else:
            out.append(b)
    return out
