"""Typed residual terms (``@br.residual``), quadratic and coupling terms and damping (paper Sec. III-A, Fig. 2).

A residual is a Python function whose parameters are annotated either with a sample type
(``br.Body``, ``br.Dof``, ``br.Tangent``) or with a Warp value type (``float``, ``wp.vec3``,
``wp.quat``, ...), and whose return annotation (``float`` or a Warp vector) gives its rows. Its
Jacobian rows come from in-kernel autodiff, or from an analytic function registered with
``@term.jacobian`` (same parameters; returns the rows with respect to the sample perturbations,
concatenated in argument order).
"""

from __future__ import annotations

import inspect
import typing

import warp as wp

from .blocksets import BlockSlice, as_slice
from .samples import SAMPLE_TYPES, Tangent


def value_type_shape(t) -> tuple[tuple[int, ...], str] | None:
    """``(shape, scalar kind 'f'|'i')`` of a Warp value type, or ``None`` if ``t`` is not one."""
    if t is float or t in (wp.float32, wp.float64, wp.float16):
        return (), "f"
    if t is int or t in (wp.int32, wp.int64, wp.uint32, wp.int8, wp.uint8, wp.int16, wp.uint16, wp.uint64):
        return (), "i"
    shape = getattr(t, "_shape_", None)
    scalar = getattr(t, "_wp_scalar_type_", None)
    if shape is not None and scalar is not None:
        kind = "f" if scalar in (wp.float32, wp.float64, wp.float16) else "i"
        return tuple(int(s) for s in shape), kind
    return None


def type_name(t) -> str:
    """``br.Body``, ``wp.vec3``, ``float``: how a user writes the type."""
    if t in SAMPLE_TYPES:
        return f"br.{t.__name__}"
    if t in (float, int, bool):
        return t.__name__
    name = wp.types.type_repr(t)
    if name.endswith("f") and name[:-1] in ("vec2", "vec3", "vec4", "quat", "transform", "mat22", "mat33", "mat44", "spatial_vector", "spatial_matrix"):
        name = name[:-1]
    return f"wp.{name}"


class Residual:
    """A typed residual term; create with ``@br.residual``.

    Attributes:
        fn: The Python function (compiled into a ``wp.func`` by the code generator).
        name: The function's name.
        params: ``[(name, annotation)]`` in signature order.
        samples: Names of the sample parameters, in order.
        values: Names of the value parameters, in order.
        rows: Residual rows per sample (1 for ``float``, ``n`` for an ``n``-vector).
        analytic: The ``@term.jacobian`` function, or ``None`` (autodiff).
    """

    def __init__(self, fn):
        if not callable(fn) or not hasattr(fn, "__code__"):
            raise TypeError(f"@br.residual decorates a Python function, got {type(fn).__name__}")
        self.fn = fn
        self.name = fn.__name__
        try:
            hints = typing.get_type_hints(fn)
        except Exception as exc:  # noqa: BLE001 - report any unresolvable annotation
            raise TypeError(f"residual {self.name!r}: cannot resolve its annotations ({exc})") from exc
        self.params = []
        for pname, p in inspect.signature(fn).parameters.items():
            if p.kind not in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD):
                raise TypeError(f"residual {self.name!r}: parameter {pname!r} must be a plain positional parameter")
            if pname not in hints:
                raise TypeError(f"residual {self.name!r}: parameter {pname!r} has no annotation; annotate it with br.Body, br.Dof, br.Tangent or a Warp value type")
            t = hints[pname]
            if t not in SAMPLE_TYPES and value_type_shape(t) is None:
                raise TypeError(
                    f"residual {self.name!r}: parameter {pname!r} is annotated {type_name(t)}, which is neither a sample type "
                    f"(br.Body, br.Dof, br.Tangent) nor a Warp value type (float, int, wp.vec3, wp.quat, ...)"
                )
            self.params.append((pname, t))
        self.samples = [n for n, t in self.params if t in SAMPLE_TYPES]
        self.values = [n for n, t in self.params if t not in SAMPLE_TYPES]
        if not self.samples:
            raise TypeError(f"residual {self.name!r}: needs at least one sample parameter (br.Body, br.Dof or br.Tangent)")
        ret = hints.get("return")
        shape = value_type_shape(ret) if ret is not None else None
        if shape is None or shape[1] != "f" or len(shape[0]) > 1:
            raise TypeError(f"residual {self.name!r}: annotate its return as float or a Warp float vector (e.g. -> wp.vec3), got {type_name(ret) if ret is not None else 'nothing'}")
        self.rows = 1 if not shape[0] else shape[0][0]
        self.return_type = ret
        self.analytic = None

    def annotation(self, pname: str):
        return dict(self.params)[pname]

    def check_bindings(self, where: str, bindings) -> None:
        """Raise ``TypeError`` (prefixed by ``where``) unless ``bindings`` names every parameter exactly once."""
        params = [n for n, _ in self.params]
        extra = [n for n in bindings if n not in params]
        missing = [n for n in params if n not in bindings]
        if extra:
            raise TypeError(f"{where}: {self.name}() has no parameter {', '.join(map(repr, extra))}; its parameters are {params}")
        if missing:
            raise TypeError(f"{where}: missing binding for {', '.join(map(repr, missing))} of {self.name}()")

    def jacobian(self, fn):
        """Register analytic Jacobian rows: same parameters, returns ``rows x (sum of sample widths)``."""
        try:
            names = list(inspect.signature(fn).parameters)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{self.name}.jacobian: expects a Python function") from exc
        mine = [n for n, _ in self.params]
        if names != mine:
            raise TypeError(f"{self.name}.jacobian: parameters {names} must equal the residual's {mine}")
        hints = typing.get_type_hints(fn)
        for n, t in self.params:
            if n in hints and hints[n] is not t:
                raise TypeError(f"{self.name}.jacobian: parameter {n!r} is annotated {type_name(hints[n])}, the residual's is {type_name(t)}")
        self.analytic = fn
        return fn

    def __call__(self, *args, **kwargs):
        raise TypeError(f"residual {self.name!r} is evaluated inside generated kernels; bind it with prob.add({self.name}, ...)")

    def __repr__(self):
        sig = ", ".join(f"{n}: {type_name(t)}" for n, t in self.params)
        return f"<br.residual {self.name}({sig}) -> {self.rows} row(s)>"


def residual(fn) -> Residual:
    """Decorator: a typed residual term (see the module docstring)."""
    return Residual(fn)


class PerInstance:
    """A weight with one value per instance: ``br.per_instance(lam)``, ``lam`` of shape ``(B,)``."""

    def __init__(self, values):
        self.values = values

    def __repr__(self):
        return f"br.per_instance({getattr(self.values, 'shape', self.values)!r})"


def per_instance(values) -> PerInstance:
    """Mark a weight array as one value per instance (shape ``(B,)``)."""
    return PerInstance(values)


class Quadratic:
    """``1/2 z^T M z`` on every block of ``blocks``; ``M`` is read by reference (``br.quadratic``).

    Attributes:
        blocks: The ``BlockSlice``.
        M: Array of shape ``(B, [T,] E, w, w)``, ``([T,] E, w, w)`` or ``(w, w)`` (float32).
    """

    name = "quadratic"

    def __init__(self, blocks, M):
        self.blocks: BlockSlice = as_slice(blocks)
        self.M = M


class Damping:
    """``lambda/2 |z|^2`` on every coordinate of ``blocks``; the weight is read by reference (``br.damping``).

    Attributes:
        blocks: The ``BlockSlice`` (tangents, dofs, free blocks or twists).
        weight: A scalar, ``br.per_instance(lam)`` or an array with one value per dof (tangents,
            dofs) or per block (free blocks, twists).
    """

    name = "damping"

    def __init__(self, blocks, weight=1.0):
        self.blocks: BlockSlice = as_slice(blocks)
        self.weight = weight


class Coupling:
    """``z_a^T C z_b`` (with its transpose: the symmetric ``[[0, C], [C^T, 0]]``) between paired blocks of
    two slices; ``C`` is read by reference (``br.coupling``).

    Attributes:
        a, b: ``BlockSlice``s of whole blocks (tangents or free blocks) selecting the same number of
            elements x frames: block ``k`` of ``a`` is coupled with block ``k`` of ``b``.
        C: Array of shape ``(w_a, w_b)``, ``(E, w_a, w_b)``, ``(T, E, w_a, w_b)`` or ``(B, T, E, w_a, w_b)``
            over ``a``'s pairs (unframed slices: ``(B, E, w_a, w_b)``); with one element per frame also
            ``(T, w_a, w_b)`` or ``(B, T, w_a, w_b)`` (float32).
    """

    name = "coupling"

    def __init__(self, a, b, C):
        self.a: BlockSlice = as_slice(a)
        self.b: BlockSlice = as_slice(b)
        self.C = C


def coupling(a, b, C) -> Coupling:
    """Coupling term ``z_a^T C z_b`` plus its transpose between block ``k`` of ``a`` and block ``k`` of
    ``b`` (e.g. adjacent frames: ``br.coupling(o[:, :-1], o[:, 1:], C)`` with ``C`` of shape
    ``(B, T-1, m, m)``), ``C`` by reference; planned as one two-entry source per pair."""
    return Coupling(a, b, C)


def quadratic(blocks, M) -> Quadratic:
    """Quadratic term ``1/2 z^T M z`` per block, ``M`` by reference."""
    return Quadratic(blocks, M)


def damping(blocks, weight=1.0) -> Damping:
    """Damping ``lambda I`` on blocks; ``weight`` scalar, ``br.per_instance(lam)`` or per-dof array."""
    return Damping(blocks, weight)


__all__ = ["Residual", "residual", "per_instance", "PerInstance", "quadratic", "Quadratic", "coupling", "Coupling", "damping", "Damping",
           "Tangent"]
