"""Collision objectives over sphere approximations of the links: ``IKObjectiveSelfCollision`` (pairs of
links) and ``IKObjectiveWorldCollision`` (links against world spheres and capsules), both
``BranchObjective``s, so both optimizers run them (Newton's ``IKOptimizerLM`` by autodiff or analytically).

Each link carries up to ``MAX_SPHERES`` spheres ``(x, y, z, r)`` in its body frame [m], packed into a
``wp.mat44`` (one sphere per row, unused rows with ``r <= 0``). They are given (``spheres={link: [...]}``),
or taken from the model's sphere, capsule, cylinder and box shapes, or, where a link has no such shape
(the shipped robots carry no meshes), generated from the skeleton: spheres of ``radius`` spaced along
the segment from the link's joint to each child's joint.

A checked item (a pair of links, or a link and an obstacle) has one residual row, the hinge
``max(0, margin - d)`` on its clearance ``d``: the smallest signed distance between their spheres
(surface to surface, negative when they overlap) [m], linearized at the state (the closest spheres'
centres move with the links' twists).
"""

from __future__ import annotations

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.newton_ik.objective import BranchObjective, Links, body_index
from newton_branch.verify.ik import quat_rotate

MAX_SPHERES = 4
"""Spheres per link (one ``wp.mat44``)."""

DEFAULT_RADIUS = 0.04
"""Radius [m] of skeleton spheres."""


@wp.func
def _closest_on_segment(p: wp.vec3, p0: wp.vec3, p1: wp.vec3) -> wp.vec3:
    seg = p1 - p0
    den = wp.dot(seg, seg)
    t = float(0.0)
    if den > 1.0e-12:
        t = wp.clamp(wp.dot(p - p0, seg) / den, 0.0, 1.0)
    return p0 + t * seg


@wp.func
def _direction(delta: wp.vec3) -> wp.vec3:
    n = wp.length(delta)
    if n > 1.0e-9:
        return delta / n
    return wp.vec3(0.0, 0.0, 1.0)


@br.residual
def link_clearance(a: br.Body, b: br.Body, spheres_a: wp.mat44, spheres_b: wp.mat44, margin: float) -> float:
    """``max(0, margin - d)``: ``d`` the smallest surface distance between the spheres of links ``a`` and
    ``b`` [m], linearized at the state along the closest spheres' centre line."""
    best = float(1.0e9)
    ca = wp.vec3(0.0)
    cb = wp.vec3(0.0)
    for i in range(4):
        if spheres_a[i, 3] > 0.0:
            pa = wp.transform_point(a.pose, wp.vec3(spheres_a[i, 0], spheres_a[i, 1], spheres_a[i, 2]))
            for j in range(4):
                if spheres_b[j, 3] > 0.0:
                    pb = wp.transform_point(b.pose, wp.vec3(spheres_b[j, 0], spheres_b[j, 1], spheres_b[j, 2]))
                    d = wp.length(pa - pb) - spheres_a[i, 3] - spheres_b[j, 3]
                    if d < best:
                        best = d
                        ca = wp.vec3(spheres_a[i, 0], spheres_a[i, 1], spheres_a[i, 2])
                        cb = wp.vec3(spheres_b[j, 0], spheres_b[j, 1], spheres_b[j, 2])
    r = float(0.0)
    if best < margin:
        pa0 = wp.transform_point(a.pose, ca)
        pb0 = wp.transform_point(b.pose, cb)
        n = _direction(pa0 - pb0)
        r = margin - best - wp.dot(n, (br.position(a, ca) - pa0) - (br.position(b, cb) - pb0))
    return r


@br.residual
def obstacle_clearance(b: br.Body, spheres: wp.mat44, p0: wp.vec3, p1: wp.vec3, radius: float, margin: float) -> float:
    """``max(0, margin - d)``: ``d`` the smallest surface distance between the spheres of link ``b`` and
    the capsule ``p0``-``p1`` of ``radius`` (a sphere where ``p0 = p1``) [m], linearized at the state."""
    best = float(1.0e9)
    cb = wp.vec3(0.0)
    for i in range(4):
        if spheres[i, 3] > 0.0:
            c = wp.vec3(spheres[i, 0], spheres[i, 1], spheres[i, 2])
            p = wp.transform_point(b.pose, c)
            d = wp.length(p - _closest_on_segment(p, p0, p1)) - spheres[i, 3] - radius
            if d < best:
                best = d
                cb = c
    r = float(0.0)
    if best < margin:
        p = wp.transform_point(b.pose, cb)
        n = _direction(p - _closest_on_segment(p, p0, p1))
        r = margin - best - wp.dot(n, br.position(b, cb) - p)
    return r


# -- spheres of the links ---------------------------------------------------------------------------


def link_spheres(model, radius: float = DEFAULT_RADIUS, spheres: dict | None = None) -> dict[int, np.ndarray]:
    """Spheres ``(k, 4)`` ``(x, y, z, r)`` in each body's frame [m], ``k <= MAX_SPHERES``, per body index:
    ``spheres`` where given (keys: link names or indices), else the model's primitive shapes, else the
    skeleton (see the module docstring).

    Raises:
        ValueError: For a link the robot does not have, or a sphere list that is not ``(k, 4)`` with
            ``1 <= k <= MAX_SPHERES`` and positive radii.
    """
    full = br.Articulation.from_newton(model)
    given = {}
    for key, value in (spheres or {}).items():
        b = body_index(full, key, "spheres")
        arr = np.asarray(value, np.float64).reshape(-1, 4) if np.size(value) else np.zeros((0, 4))
        if not 1 <= len(arr) <= MAX_SPHERES or np.any(arr[:, 3] <= 0) or not np.all(np.isfinite(arr)):
            raise ValueError(f"spheres of link {full.body_names[b]!r}: give 1..{MAX_SPHERES} spheres (x, y, z, r) with r > 0 [m]")
        given[b] = arr
    shapes = _shape_spheres(model)
    X_p = model.joint_X_p.numpy()
    child = model.joint_child.numpy()
    parent_of = {int(child[j]): j for j in range(model.joint_count)}
    out = {}
    for b in range(full.n_bodies):
        if b in given:
            out[b] = given[b]
        elif b in shapes:
            out[b] = shapes[b][:MAX_SPHERES]
        else:
            kids = [c for c in range(full.n_bodies) if full.parent[c] == b and c in parent_of]
            ends = sorted((X_p[parent_of[c]][:3] for c in kids), key=lambda p: -np.linalg.norm(p))
            out[b] = _skeleton(ends, radius)
    return out


def _skeleton(ends, radius: float) -> np.ndarray:
    """Spheres along the segments from the origin to ``ends`` (farthest first), at most ``MAX_SPHERES``."""
    pts = [np.zeros(3)]
    for end in ends:
        length = float(np.linalg.norm(end))
        if length < radius:
            continue
        n = min(MAX_SPHERES - len(pts), max(1, int(np.ceil(length / (1.5 * radius)))))
        pts += [end * (k + 1) / n for k in range(n)]
        if len(pts) >= MAX_SPHERES:
            break
    return np.array([[*p, radius] for p in pts[:MAX_SPHERES]])


def _shape_spheres(model) -> dict[int, np.ndarray]:
    """Spheres of the model's sphere, capsule, cylinder and box shapes, per body (meshes are skipped)."""
    import newton

    if not getattr(model, "shape_count", 0):
        return {}
    kind = model.shape_type.numpy()
    body = model.shape_body.numpy()
    scale = model.shape_scale.numpy()
    X = model.shape_transform.numpy()
    out: dict[int, list] = {}
    for s in range(model.shape_count):
        b = int(body[s])
        if b < 0:
            continue
        p, q = X[s][:3], X[s][3:]
        axis = quat_rotate(q, np.array([0.0, 0.0, 1.0]))
        t = int(kind[s])
        if t == int(newton.GeoType.SPHERE):
            pts, r = [p], scale[s][0]
        elif t in (int(newton.GeoType.CAPSULE), int(newton.GeoType.CYLINDER)):
            r, h = scale[s][0], scale[s][1]
            n = min(MAX_SPHERES, max(2, int(np.ceil(2 * h / max(r, 1e-6))) + 1))
            pts = [p + axis * h * (2 * k / (n - 1) - 1) for k in range(n)]
        elif t == int(newton.GeoType.BOX):
            half = np.asarray(scale[s][:3], np.float64)
            long = int(np.argmax(half))
            r = float(np.sort(half)[1])
            direction = quat_rotate(q, np.eye(3)[long])
            n = min(MAX_SPHERES, max(1, int(np.ceil(half[long] / max(r, 1e-6)))))
            pts = [p + direction * (half[long] - r) * (0.0 if n == 1 else 2 * k / (n - 1) - 1) for k in range(n)]
        else:
            continue
        out.setdefault(b, []).extend([*pt, float(r)] for pt in pts)
    return {b: np.array(v[:MAX_SPHERES]) for b, v in out.items()}


def _packed(table: np.ndarray) -> np.ndarray:
    """``(k, 4)`` spheres as a ``(4, 4)`` block (unused rows ``r = -1``)."""
    out = np.zeros((MAX_SPHERES, 4), np.float32)
    out[:, 3] = -1.0
    out[: len(table)] = table
    return out


def _world(body_q: np.ndarray, table: np.ndarray) -> np.ndarray:
    """World centres ``(n, k, 3)`` of body-frame spheres ``table`` ``(k, 4)`` under poses ``(n, 7)``."""
    c = np.broadcast_to(table[None, :, :3], (len(body_q), len(table), 3))
    return body_q[:, None, :3] + quat_rotate(body_q[:, None, 3:], c)


# -- objectives -------------------------------------------------------------------------------------


class IKObjectiveSelfCollision(BranchObjective):
    """Keep pairs of links apart: one row per pair, ``max(0, margin - d)`` on their clearance ``d``.

    Args:
        model: The ``newton.Model`` (links are resolved and spheres built now).
        pairs: ``"auto"``: every pair of links that are not adjacent in the tree (parent and child) and
            whose clearance at the model's ``joint_q`` is at least ``margin`` (links that touch at rest
            are not checked); or a sequence of ``(link_a, link_b)`` (names or body indices).
        margin: Clearance to keep [m]; weight: residual weight.
        spheres: ``{link: [(x, y, z, r), ...]}`` overriding the generated spheres; radius: of skeleton spheres [m].
        exclude_adjacent: Drop parent-child pairs (also from a given list).

    Raises:
        ValueError: Naming a link the robot does not have, a pair of one link, or no pair left.
    """

    residual = link_clearance

    def __init__(self, model, pairs="auto", margin: float = 0.02, weight: float = 1.0, *, spheres: dict | None = None,
                 radius: float = DEFAULT_RADIUS, exclude_adjacent: bool = True):
        full = br.Articulation.from_newton(model)
        if not np.isfinite(margin) or margin < 0:
            raise ValueError(f"IKObjectiveSelfCollision: margin must be finite and >= 0 [m], got {margin!r}")
        self.spheres = link_spheres(model, radius, spheres)
        adjacent = {(b, full.parent[b]) for b in range(full.n_bodies)} | {(full.parent[b], b) for b in range(full.n_bodies)}
        if isinstance(pairs, str):
            if pairs != "auto":
                raise ValueError(f"IKObjectiveSelfCollision: pairs={pairs!r}; give 'auto' or a list of (link_a, link_b)")
            candidates = [(a, b) for a in range(full.n_bodies) for b in range(a + 1, full.n_bodies)]
            rest = _rest_poses(model)
            candidates = [(a, b) for a, b in candidates if (a, b) not in adjacent
                          and _clearance(rest[None, a], self.spheres[a], rest[None, b], self.spheres[b])[0] >= margin]
        else:
            candidates = []
            for k, pair in enumerate(pairs):
                if len(pair) != 2:
                    raise ValueError(f"IKObjectiveSelfCollision: pair {k} is {pair!r}; give (link_a, link_b)")
                a, b = (body_index(full, key, f"IKObjectiveSelfCollision: pair {k}") for key in pair)
                if a == b:
                    raise ValueError(f"IKObjectiveSelfCollision: pair {k} names link {full.body_names[a]!r} twice")
                if not (exclude_adjacent and (a, b) in adjacent):
                    candidates.append((a, b))
        if not candidates:
            raise ValueError("IKObjectiveSelfCollision: no pair of links left to check")
        self.pairs = tuple(candidates)
        self.margin = float(margin)
        self.link_names = tuple((full.body_names[a], full.body_names[b]) for a, b in self.pairs)
        super().__init__(a=Links([a for a, _ in self.pairs]), b=Links([b for _, b in self.pairs]),
                         spheres_a=np.stack([_packed(self.spheres[a]) for a, _ in self.pairs]),
                         spheres_b=np.stack([_packed(self.spheres[b]) for _, b in self.pairs]), margin=self.margin, weight=weight)

    def clearances(self, body_q) -> np.ndarray:
        """Clearance ``d`` [m] of every pair ``(n, pairs)`` for body poses ``(n, body_count, 7)`` (numpy)."""
        body_q = np.asarray(body_q, np.float64)
        return np.stack([_clearance(body_q[:, a], self.spheres[a], body_q[:, b], self.spheres[b]) for a, b in self.pairs], axis=1)


class IKObjectiveWorldCollision(BranchObjective):
    """Keep links outside world obstacles: one row per (link, obstacle), ``max(0, margin - d)``.

    Args:
        model: The ``newton.Model``.
        obstacles: ``(K, 4)`` spheres ``(x, y, z, r)`` or ``(K, 7)`` capsules ``(x0, y0, z0, x1, y1, z1, r)``
            in world coordinates [m] (a sequence may mix both), shared by every problem.
        margin: Clearance to keep [m]; weight: residual weight.
        links: Links to check (names or indices), default every link with spheres.
        spheres, radius: As ``IKObjectiveSelfCollision``.

    Raises:
        ValueError: For an obstacle that is not 4 or 7 finite numbers with r >= 0, or an unknown link.
    """

    residual = obstacle_clearance

    def __init__(self, model, obstacles, margin: float = 0.02, weight: float = 1.0, *, links=None, spheres: dict | None = None,
                 radius: float = DEFAULT_RADIUS):
        full = br.Articulation.from_newton(model)
        caps = []
        for k, ob in enumerate(obstacles if not isinstance(obstacles, np.ndarray) or obstacles.ndim > 1 else [obstacles]):
            ob = np.asarray(ob, np.float64).reshape(-1)
            if ob.size == 4:
                ob = np.concatenate([ob[:3], ob[:3], ob[3:]])
            if ob.size != 7 or not np.all(np.isfinite(ob)) or ob[6] < 0:
                raise ValueError(f"IKObjectiveWorldCollision: obstacle {k}: give (x, y, z, r) or (x0, y0, z0, x1, y1, z1, r) with r >= 0 [m]")
            caps.append(ob)
        if not caps:
            raise ValueError("IKObjectiveWorldCollision: no obstacles")
        if not np.isfinite(margin) or margin < 0:
            raise ValueError(f"IKObjectiveWorldCollision: margin must be finite and >= 0 [m], got {margin!r}")
        self.spheres = link_spheres(model, radius, spheres)
        bodies = list(range(full.n_bodies)) if links is None else [body_index(full, key, "IKObjectiveWorldCollision: links") for key in links]
        self.obstacles = np.array(caps)
        self.margin = float(margin)
        self.items = tuple((b, k) for b in bodies for k in range(len(caps)))
        super().__init__(b=Links([b for b, _ in self.items]), spheres=np.stack([_packed(self.spheres[b]) for b, _ in self.items]),
                         p0=np.array([caps[k][:3] for _, k in self.items], np.float32), p1=np.array([caps[k][3:6] for _, k in self.items], np.float32),
                         radius=np.array([caps[k][6] for _, k in self.items], np.float32), margin=self.margin, weight=weight)

    def clearances(self, body_q) -> np.ndarray:
        """Clearance ``d`` [m] of every (link, obstacle) ``(n, items)`` for body poses ``(n, body_count, 7)``."""
        body_q = np.asarray(body_q, np.float64)
        out = []
        for b, k in self.items:
            c = _world(body_q[:, b], self.spheres[b])
            p0, p1, r = self.obstacles[k][:3], self.obstacles[k][3:6], self.obstacles[k][6]
            seg = p1 - p0
            den = float(seg @ seg)
            t = np.clip(((c - p0) @ seg) / den, 0.0, 1.0) if den > 1e-12 else np.zeros(c.shape[:2])
            d = np.linalg.norm(c - (p0 + t[..., None] * seg), axis=-1) - self.spheres[b][:, 3] - r
            out.append(d.min(axis=1))
        return np.stack(out, axis=1)


def _clearance(qa: np.ndarray, ta: np.ndarray, qb: np.ndarray, tb: np.ndarray) -> np.ndarray:
    """Smallest surface distance ``(n,)`` between the spheres ``ta``, ``tb`` of two bodies at poses ``(n, 7)``."""
    ca, cb = _world(qa, ta), _world(qb, tb)
    d = np.linalg.norm(ca[:, :, None] - cb[:, None, :], axis=-1) - ta[None, :, None, 3] - tb[None, None, :, 3]
    return d.reshape(len(qa), -1).min(axis=1)


def _rest_poses(model) -> np.ndarray:
    from .metrics import forward_kinematics

    return forward_kinematics(model, model.joint_q.numpy()[None])[0].astype(np.float64)
