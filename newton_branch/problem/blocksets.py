"""Blocks of unknowns and their slices (paper Sec. III-A). Pure Python: the planner reads these.

Three kinds of block set carry an instance axis ``B`` and optionally a frame axis ``T``: ``TangentSet``
(``br.tangents``: the joint tangents ``u_b``, ``d_b`` coordinates per body; ``u.dofs`` one dof at a time),
``TwistSet`` (``br.twists``: the body twists ``x_b``, tied to the tangents by ``x_b = X_b x_pa(b) + S_b u_b``)
and ``FreeBlockSet`` (``br.blocks``: free blocks ``o`` of a fixed width).

Indexing a set gives a ``BlockSlice``: ``x[hands]``, ``x[hands, 5]``, ``u.dofs[:, 1:]`` (elements first: ints,
names, slices or lists; then frames). Arrays given here (``q``, ``pose``, ``S``, ``X``) are held by reference.
``SetInfo.of(s)`` and ``symbolic_slice(sl)`` are structure-only snapshots (no arrays): what a plan keeps, so
that ``br.compile`` binds the arrays of the problem it is given.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

from .articulation import Articulation

_keys = itertools.count()


class BlockSet:
    """Common part of the three block sets. ``kind`` is ``"tangent"``, ``"twist"`` or ``"free"``."""

    kind = ""
    sample_kind = ""

    def __init__(self, name: str, instances: int, frames: int | None, n_elements: int):
        self.name = name
        self.instances = _positive_int(instances, f"{name}: instances")
        self.frames = None if frames is None else _positive_int(frames, f"{name}: frames")
        self.n_elements = n_elements
        self.key = next(_keys)

    @property
    def n_frames(self) -> int:
        """Length of the frame axis (1 for a set without one)."""
        return self.frames or 1

    def element_width(self, i: int) -> int:
        raise NotImplementedError

    def element_label(self, i: int) -> str:
        return str(i)

    def _element_index(self, key) -> int:
        if isinstance(key, bool) or not isinstance(key, int):
            raise TypeError(f"{self.name}: element selector {key!r} must be an int")
        if not -self.n_elements <= key < self.n_elements:
            raise IndexError(f"{self.name}: element {key} out of range 0..{self.n_elements - 1}")
        return key % self.n_elements

    def __getitem__(self, key) -> BlockSlice:
        return _make_slice(self, self, self.sample_kind, key)

    def all(self) -> BlockSlice:
        return self[:]

    def __repr__(self):
        frames = f", frames={self.frames}" if self.frames else ""
        return f"<{type(self).__name__} {self.name!r}: {self.n_elements} blocks, instances={self.instances}{frames}>"


class TangentSet(BlockSet):
    """Joint tangents ``u_b`` of an articulation (``br.tangents``); the unknowns of the problem.

    Attributes:
        robot: The ``Articulation``.
        q: Joint coordinates per dof, read by ``br.Dof`` samples as ``d.q``; shape
            ``(B, [T,] n_dofs)`` (float32), held by reference. ``None`` until a solver needs it.
    """

    kind = "tangent"
    sample_kind = "tangent"

    def __init__(self, robot: Articulation, instances: int, frames: int | None, q=None, name: str = "u"):
        if not isinstance(robot, Articulation):
            raise TypeError(f"br.tangents: robot must be a br.Articulation (e.g. br.Articulation.from_newton(model)), got {type(robot).__name__}")
        super().__init__(name, instances, frames, robot.n_bodies)
        self.robot = robot
        self.q = q
        self.twists: TwistSet | None = None
        self.dofs = DofSet(self)

    def element_width(self, i: int) -> int:
        return self.robot.dof_width[i]

    def element_label(self, i: int) -> str:
        return self.robot.short_name(i)

    def _element_index(self, key) -> int:
        return self.robot.body_index(key) if isinstance(key, str) else super()._element_index(key)


class DofSet:
    """The unknowns of a ``TangentSet`` one scalar dof at a time (``u.dofs``), in dof-vector order."""

    kind = "dof"
    sample_kind = "dof"

    def __init__(self, tangents: TangentSet):
        self.tangents = tangents
        self.name = f"{tangents.name}.dofs"
        self.n_elements = tangents.robot.n_dofs

    def element_width(self, i: int) -> int:
        return 1

    def element_label(self, i: int) -> str:
        b, j = self.tangents.robot.dof_body[i]
        return f"{self.tangents.robot.short_name(b)}:{j}"

    def _element_index(self, key) -> int:
        if isinstance(key, str):
            raise TypeError(f"{self.name}: select dofs by index; to select a body's dofs use {self.tangents.name}[{key!r}]")
        return BlockSet._element_index(self, key)

    def __getitem__(self, key) -> BlockSlice:
        return _make_slice(self, self.tangents, "dof", key)

    def all(self) -> BlockSlice:
        return self[:]

    @property
    def n_frames(self) -> int:
        return self.tangents.n_frames

    @property
    def frames(self):
        return self.tangents.frames

    @property
    def instances(self):
        return self.tangents.instances

    def __repr__(self):
        return f"<DofSet {self.name!r}: {self.n_elements} dofs>"


class TwistSet(BlockSet):
    """Body twists ``x_b`` (``br.twists``): ``x_b = X_b x_pa(b) + S_b u_b``, ``x_world = 0``.

    Attributes:
        tangents: The ``TangentSet`` ``u`` the twists are tied to.
        pose: Body poses, shape ``(B, [T,] n_bodies)`` of ``wp.transform``, read by ``br.Body``.
        S: Motion subspaces per dof, shape ``(B, [T,] n_dofs)`` of ``wp.spatial_vector`` (column
            ``j`` of ``S_b`` for the dof ``dof_start[b] + j``).
        X: Optional frame changes ``X_b``, shape ``(B, [T,] n_bodies)`` of 6x6; ``None`` means
            identity (all twists in one common frame, Newton's world-frame convention).
    """

    kind = "twist"
    sample_kind = "twist"

    def __init__(self, tangents: TangentSet, pose=None, S=None, X=None, name: str = "x"):
        if not isinstance(tangents, TangentSet):
            raise TypeError(f"br.twists: u must be a tangent set from br.tangents, got {type(tangents).__name__}")
        if tangents.twists is not None:
            raise ValueError(f"br.twists: tangents {tangents.name!r} already have twists {tangents.twists.name!r}; reuse them")
        super().__init__(name, tangents.instances, tangents.frames, tangents.robot.n_bodies)
        self.tangents = tangents
        self.pose, self.S, self.X = pose, S, X
        tangents.twists = self

    @property
    def robot(self) -> Articulation:
        return self.tangents.robot

    @property
    def has_frame_change(self) -> bool:
        return self.X is not None

    def element_width(self, i: int) -> int:
        return 6

    def element_label(self, i: int) -> str:
        return self.robot.short_name(i)

    def _element_index(self, key) -> int:
        return self.robot.body_index(key) if isinstance(key, str) else super()._element_index(key)


class FreeBlockSet(BlockSet):
    """``count`` free blocks ``o`` of ``width`` coordinates each (``br.blocks``), per instance and frame."""

    kind = "free"
    sample_kind = "free"

    def __init__(self, width: int, instances: int, frames: int | None, count: int = 1, name: str = "o"):
        super().__init__(name, instances, frames, _positive_int(count, f"br.blocks {name!r}: count"))
        self.width = _positive_int(width, f"br.blocks {name!r}: width")

    def element_width(self, i: int) -> int:
        return self.width


@dataclass(frozen=True)
class SetInfo:
    """The structure of a block set without its arrays (what plans, reports and tables read).

    Attributes:
        key: The set's identity (``BlockSet.key``; a ``DofSet`` shares its tangents' key).
        kind: ``"tangent"``, ``"twist"``, ``"free"`` or ``"dof"``.
        name: The set's name.
        instances: Instance count ``B``.
        frames: Frame count ``T``, or ``None`` without a frame axis.
        widths: Coordinates per element.
        labels: Label per element (body short names, ``body:j`` for dofs, indices for free blocks).
        robot: The ``Articulation`` of a tangent, twist or dof set, else ``None``.
        has_frame_change: Twists: whether frame changes ``X_b`` are bound.
        tangents_key: Twists: the key of their tangent set.
        twists_key: Tangents: the key of their twist set (``None``: none declared).
    """

    key: int
    kind: str
    name: str
    instances: int
    frames: int | None
    widths: tuple[int, ...]
    labels: tuple[str, ...]
    robot: Articulation | None = None
    has_frame_change: bool = False
    tangents_key: int | None = None
    twists_key: int | None = None

    @property
    def n_elements(self) -> int:
        return len(self.widths)

    @property
    def n_frames(self) -> int:
        return self.frames or 1

    def element_width(self, i: int) -> int:
        return self.widths[i]

    def element_label(self, i: int) -> str:
        return self.labels[i]

    @staticmethod
    def of(s) -> SetInfo:
        """The snapshot of a ``BlockSet`` or ``DofSet`` (a ``SetInfo`` stays itself)."""
        if isinstance(s, SetInfo):
            return s
        n = range(s.n_elements)
        base = s.tangents if isinstance(s, DofSet) else s
        twists = getattr(s, "twists", None) if isinstance(s, TangentSet) else None
        return SetInfo(
            key=base.key, kind=s.kind, name=s.name, instances=s.instances, frames=s.frames,
            widths=tuple(s.element_width(i) for i in n), labels=tuple(s.element_label(i) for i in n),
            robot=getattr(base, "robot", None), has_frame_change=bool(getattr(s, "has_frame_change", False)),
            tangents_key=s.tangents.key if isinstance(s, TwistSet) else None,
            twists_key=None if twists is None else twists.key,
        )


@dataclass(eq=False)
class BlockSlice:
    """A selection of blocks: ``elements`` x ``frames`` of one set; samples ordered frame-major.

    Attributes:
        owner: The set that was indexed (a ``TangentSet``, ``DofSet``, ``TwistSet`` or ``FreeBlockSet``).
        base: The block set holding the unknowns (the ``TangentSet`` for a ``DofSet``).
        kind: ``"tangent"``, ``"dof"``, ``"twist"`` or ``"free"``.
        elements: Selected element indices.
        frames: Selected frame indices.
    """

    owner: object
    base: BlockSet
    kind: str
    elements: tuple[int, ...]
    frames: tuple[int, ...]

    @property
    def n_samples(self) -> int:
        return len(self.elements) * len(self.frames)

    @functools.cached_property
    def frame_set(self) -> frozenset:
        return frozenset(self.frames)

    @property
    def has_frame_axis(self) -> bool:
        return self.base.frames is not None

    @property
    def name(self) -> str:
        return self.owner.name

    def describe(self) -> str:
        """Short text like ``x[left_hand, right_hand]``, ``u.dofs[0:35, 1:128]`` (elements, then frames)."""
        labels = [self.owner.element_label(i) for i in self.elements]
        els = _range_text(self.elements) if len(labels) > 4 else ", ".join(labels)
        if self.base.frames is None:
            return f"{self.owner.name}[{els}]"
        return f"{self.owner.name}[{els}; frames {_range_text(self.frames)}]"

    def __repr__(self):
        return f"<BlockSlice {self.describe()}>"


def symbolic_slice(sl: BlockSlice) -> BlockSlice:
    """``sl`` over ``SetInfo`` snapshots of its owner and base: the same selection, no arrays."""
    return BlockSlice(SetInfo.of(sl.owner), SetInfo.of(sl.base), sl.kind, sl.elements, sl.frames)


def as_slice(obj) -> BlockSlice:
    """A ``BlockSlice`` for a set (all of it) or a slice (itself)."""
    if isinstance(obj, BlockSlice):
        return obj
    if isinstance(obj, (BlockSet, DofSet)):
        return obj.all()
    raise TypeError(f"expected a block set or slice (br.tangents, br.twists, br.blocks, u.dofs, x[...]), got {type(obj).__name__}")


def _make_slice(owner, base: BlockSet, kind: str, key) -> BlockSlice:
    if isinstance(key, tuple):
        if len(key) != 2:
            raise IndexError(f"{owner.name}[...]: give at most two selectors (elements, frames), got {len(key)}")
        el_key, fr_key = key
    else:
        el_key, fr_key = key, slice(None)
    elements = _select(el_key, owner.n_elements, owner._element_index, f"{owner.name}: element")
    if base.frames is None and not (isinstance(fr_key, slice) and fr_key == slice(None)) and fr_key not in (0, -1):
        raise IndexError(f"{owner.name}: has no frame axis (declare frames=T); only ':' or 0 select its single frame")
    frames = _select(fr_key, base.n_frames, lambda t: _int_index(t, base.n_frames, f"{owner.name}: frame"), f"{owner.name}: frame")
    if not elements:
        raise IndexError(f"{owner.name}[...]: the element selector {el_key!r} selects nothing")
    if not frames:
        raise IndexError(f"{owner.name}[...]: the frame selector {fr_key!r} selects nothing")
    return BlockSlice(owner, base, kind, tuple(elements), tuple(frames))


def _select(key, n: int, index_of, what: str) -> list[int]:
    if isinstance(key, slice):
        return list(range(n))[key]
    if key is Ellipsis:
        return list(range(n))
    if isinstance(key, (int, str)) and not isinstance(key, bool):
        return [index_of(key)]
    if hasattr(key, "tolist"):
        key = key.tolist()
        if not isinstance(key, list):
            return [index_of(key)]
    if isinstance(key, (list, tuple, range)):
        out = [index_of(k) for k in key]
        if len(set(out)) != len(out):
            raise IndexError(f"{what} selector {list(key)!r} names an element twice")
        return out
    raise TypeError(f"{what} selector must be an int, a name, a slice or a list, not {type(key).__name__}")


def _int_index(t, n: int, what: str) -> int:
    if isinstance(t, bool) or not isinstance(t, int):
        raise TypeError(f"{what} selector {t!r} must be an int")
    if not -n <= t < n:
        raise IndexError(f"{what} {t} out of range 0..{n - 1}")
    return t % n


def _positive_int(v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise ValueError(f"{what} must be a positive int, got {v!r}")
    return v


def _range_text(idx) -> str:
    """``3``, ``0:35`` for a contiguous run, else the list."""
    idx = list(idx)
    if len(idx) == 1:
        return str(idx[0])
    if idx == list(range(idx[0], idx[0] + len(idx))):
        return f"{idx[0]}:{idx[-1] + 1}"
    return "[" + ", ".join(map(str, idx[:6])) + (", ..." if len(idx) > 6 else "") + "]"
