"""``br.Problem``: terms bound to block slices, validated when added (paper Sec. III-A, Fig. 2).

Value arguments and weights bind arrays by reference (``wp.array``) or by value (numpy arrays and
scalars, copied when a solver is compiled). With ``E`` the selected elements and ``Ts`` the
selected frames of the samples, a value array has leading shape

* ``(E,)`` (shared by every instance and frame) or ``(B, E)`` for sets without a frame axis;
* ``(E,)``, ``(Ts, E)`` or ``(B, Ts, E)`` for sets with one,

followed by the shape of the annotated type (``(3,)`` for ``wp.vec3``, ``(4,)`` for ``wp.quat``).
A Python scalar, tuple, Warp value or array of just the type's shape is shared by all samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .blocksets import BlockSlice, FreeBlockSet, TangentSet, TwistSet, as_slice
from .samples import SAMPLE_TYPES
from .terms import Coupling, Damping, PerInstance, Quadratic, Residual, type_name, value_type_shape
from .termspec import TermSpec


def tangents(robot, instances: int = 1, frames: int | None = None, q=None, name: str = "u") -> TangentSet:
    """Joint tangents ``u_b`` of ``robot`` for ``instances`` problems (and ``frames`` frames each)."""
    return TangentSet(robot, instances, frames, q=q, name=name)


def twists(u: TangentSet, pose=None, S=None, X=None, name: str = "x") -> TwistSet:
    """Body twists ``x_b = X_b x_pa(b) + S_b u_b`` tied to ``u`` (see ``TwistSet`` for the arrays)."""
    return TwistSet(u, pose=pose, S=S, X=X, name=name)


def blocks(width: int, instances: int = 1, frames: int | None = None, count: int = 1, name: str = "o") -> FreeBlockSet:
    """``count`` free blocks of ``width`` coordinates per instance (and frame)."""
    return FreeBlockSet(width, instances, frames, count=count, name=name)


@dataclass(frozen=True)
class BoundTerm:
    """A term as added: its object, name, weight, bindings (parameter -> slice or value) and symbolic spec."""

    term: object
    name: str
    weight: object
    bindings: dict
    spec: TermSpec


class Problem:
    """Blocks, relations and terms. ``add`` validates a term completely before recording it."""

    def __init__(self):
        self._terms: list[BoundTerm] = []
        self._instances: int | None = None
        self._instances_from = ""

    @property
    def terms(self) -> tuple[BoundTerm, ...]:
        return tuple(self._terms)

    @property
    def instances(self) -> int:
        if self._instances is None:
            raise ValueError("the problem has no terms yet")
        return self._instances

    def add(self, term, weight=None, name: str | None = None, **bindings) -> BoundTerm:
        """Bind ``term`` (a ``@br.residual``, ``br.quadratic(...)``, ``br.coupling(...)`` or ``br.damping(...)``).

        Args:
            term: The term.
            weight: For residuals: a scalar, an array with one value per sample (leading shapes as
                for value arrays) or ``br.per_instance(w)``; multiplies residual and rows.
            name: Name used in reports and errors (default: the function's name, made unique).
            **bindings: One per residual parameter: a block slice (``x[hands]``, ``u.dofs[:, 1:]``)
                for sample parameters, an array or scalar for value parameters.

        Raises:
            ValueError / TypeError: naming the term and argument, for a binding of the wrong kind,
                shape, dtype, instance count or range. Nothing is recorded on error.
        """
        label = name or self._unique_name(getattr(term, "name", type(term).__name__))
        if isinstance(term, Residual):
            if weight is None:
                weight = 1.0
            bound, spec = self._bind_residual(term, label, weight, bindings)
        elif isinstance(term, (Quadratic, Coupling, Damping)):
            if bindings:
                raise TypeError(f"term {label!r}: {term.name} terms take no bindings; pass the blocks to br.{term.name}(...)")
            if weight is not None:
                raise TypeError(f"term {label!r}: give a {term.name} term's coefficients to br.{term.name}(...), not weight=")
            bound, spec = self._bind_coupling(term, label) if isinstance(term, Coupling) else self._bind_block_term(term, label)
        else:
            raise TypeError(
                f"prob.add: expected a @br.residual function, br.quadratic(...), br.coupling(...) or br.damping(...), got {type(term).__name__}"
            )
        b = BoundTerm(term, label, weight, bound, spec)
        instances = spec.samples[0].base.instances
        if self._instances is None:
            self._instances, self._instances_from = instances, label
        self._terms.append(b)
        return b

    # -- validation -------------------------------------------------------------------------------
    def _unique_name(self, base: str) -> str:
        names = {t.name for t in self._terms}
        if base not in names:
            return base
        k = 2
        while f"{base}#{k}" in names:
            k += 1
        return f"{base}#{k}"

    def _check_instances(self, label: str, arg: str, sl: BlockSlice):
        B = sl.base.instances
        if self._instances is not None and B != self._instances:
            raise ValueError(
                f"term {label!r}: argument {arg!r} ({sl.describe()}) has {B} instances but the problem has "
                f"{self._instances} (from term {self._instances_from!r}); every block set of a problem shares one instance count"
            )

    def _bind_residual(self, term: Residual, label: str, weight, bindings: dict):
        term.check_bindings(f"term {label!r}", bindings)
        slices = []
        for n in term.samples:
            t = term.annotation(n)
            sl = bindings[n]
            if not isinstance(sl, BlockSlice):
                try:
                    sl = as_slice(sl)
                except TypeError:
                    raise TypeError(f"term {label!r}: argument {n!r} is a sample ({type_name(t)}); bind it to a block slice, got {type(bindings[n]).__name__}") from None
            want = SAMPLE_TYPES[t]
            ok = sl.kind == want or (want == "tangent" and sl.kind == "free")
            if not ok:
                hint = {"twist": "a twists slice such as x[bodies]", "dof": "a dof slice such as u.dofs[...]",
                        "tangent": "a tangent slice u[bodies] or free blocks o[...]"}[want]
                raise TypeError(
                    f"term {label!r}: argument {n!r} is annotated {type_name(t)} but is bound to {sl.describe()} "
                    f"({sl.kind} samples); bind it to {hint}"
                )
            if want == "tangent":
                w, widths = _single_width(sl)
                if w is None:
                    raise ValueError(
                        f"term {label!r}: argument {n!r} ({sl.describe()}) selects blocks of widths {widths}; "
                        f"a br.Tangent argument needs blocks of one nonzero width"
                    )
            self._check_instances(label, n, sl)
            slices.append((n, sl))
        shape0 = (len(slices[0][1].elements), len(slices[0][1].frames))
        for n, sl in slices[1:]:
            shape = (len(sl.elements), len(sl.frames))
            if shape != shape0:
                raise ValueError(
                    f"term {label!r}: sample arguments must select the same elements x frames; {slices[0][0]!r} "
                    f"({slices[0][1].describe()}) has {shape0[0]} x {shape0[1]}, {n!r} ({sl.describe()}) has {shape[0]} x {shape[1]}"
                )
        ref = slices[0][1]
        framed = any(sl.has_frame_axis for _, sl in slices)
        bound = {n: sl for n, sl in slices}
        for n in term.values:
            bound[n] = _check_value(label, n, term.annotation(n), bindings[n], ref, framed)
        _check_weight(label, weight, ref, framed, per_dof=False)
        spec = TermSpec(label, "residual", term.rows, tuple(sl for _, sl in slices), stored=True)
        return bound, spec

    def _bind_coupling(self, term: Coupling, label: str):
        widths = []
        for arg, sl in (("a", term.a), ("b", term.b)):
            self._check_instances(label, arg, sl)
            if sl.kind not in ("tangent", "free"):
                raise ValueError(f"term {label!r}: br.coupling argument {arg!r} ({sl.describe()}) is a {sl.kind} slice; it couples whole "
                                 f"blocks: tangents u[...] or free blocks o[...]")
            w, found = _single_width(sl)
            if w is None:
                raise NotImplementedError(f"term {label!r}: br.coupling argument {arg!r} ({sl.describe()}) selects blocks of widths "
                                          f"{found}; it needs blocks of one nonzero width")
            widths.append(w)
        a, b = term.a, term.b
        if (len(a.elements), len(a.frames)) != (len(b.elements), len(b.frames)):
            raise ValueError(f"term {label!r}: br.coupling pairs block k of 'a' with block k of 'b'; 'a' ({a.describe()}) selects "
                             f"{len(a.elements)} x {len(a.frames)} elements x frames, 'b' ({b.describe()}) {len(b.elements)} x {len(b.frames)}")
        if a.base.key == b.base.key and any(fa == fb and ea == eb for fa, fb in zip(a.frames, b.frames)
                                            for ea, eb in zip(a.elements, b.elements)):
            raise ValueError(f"term {label!r}: br.coupling couples a block with itself ({a.describe()} and {b.describe()}); "
                             f"use br.quadratic for a block's own matrix")
        framed = a.has_frame_axis or b.has_frame_axis
        _check_array(label, "C", term.C, list(matrix_layouts(a, framed)), tuple(widths), "f", None)
        return {"a": a, "b": b}, TermSpec(label, "coupling", 0, (a, b), stored=False)

    def _bind_block_term(self, term, label: str):
        sl = term.blocks
        self._check_instances(label, "blocks", sl)
        framed = sl.has_frame_axis
        if isinstance(term, Quadratic):
            if sl.kind == "dof":
                raise ValueError(f"term {label!r}: br.quadratic acts on whole blocks; use the tangents u (or br.damping for dofs)")
            w, widths = _single_width(sl)
            if w is None:
                raise NotImplementedError(
                    f"term {label!r}: br.quadratic over {sl.describe()} with block widths {widths}; "
                    f"it needs blocks of one nonzero width (e.g. twists, or free blocks)"
                )
            _check_array(label, "M", term.M, list(matrix_layouts(sl, framed)), (w, w), "f", None)
        else:
            _check_weight(label, term.weight, sl, framed, per_dof=sl.kind in ("tangent", "dof"))
        kind = "quadratic" if isinstance(term, Quadratic) else "damping"
        return {"blocks": sl}, TermSpec(label, kind, 0, (sl,), stored=False)


def value_layouts(sl: BlockSlice, framed: bool, count: int | None = None) -> dict:
    """Allowed leading shapes of a value array bound with samples ``sl`` (see the module docstring),
    each with the 3-D view ``(B|1, Ts|1, E|1)`` the solver reads it through. ``count`` replaces the
    element count (coordinates of a per-dof damping weight)."""
    E = len(sl.elements) if count is None else count
    B, T = sl.base.instances, len(sl.frames)
    if framed:
        return {(): (1, 1, 1), (E,): (1, 1, E), (T, E): (1, T, E), (B, T, E): (B, T, E)}
    return {(): (1, 1, 1), (E,): (1, 1, E), (B, E): (B, 1, E)}


def matrix_layouts(sl: BlockSlice, framed: bool) -> dict:
    """``value_layouts`` of a matrix per block of ``sl`` (a quadratic term's ``M``) or per pair (a
    coupling's ``C``) and, where ``sl`` selects one element per frame, also ``(T,)`` and ``(B, T)``
    (a matrix per frame, without the element axis: a ``wp.array`` has at most 4 dimensions)."""
    out = value_layouts(sl, framed)
    if framed and len(sl.elements) == 1:
        B, T = sl.base.instances, len(sl.frames)
        out.setdefault((T,), (1, T, 1))
        out.setdefault((B, T), (B, T, 1))
    return out


def _leading_shapes(sl: BlockSlice, framed: bool, count: int | None = None) -> list[tuple]:
    return list(value_layouts(sl, framed, count))


def _single_width(sl: BlockSlice) -> tuple[int | None, list[int]]:
    """``(w, widths)``: the one nonzero width of the blocks ``sl`` selects (``None`` where they have
    several widths or width 0) and their sorted distinct widths (for the error message)."""
    widths = sorted({sl.owner.element_width(e) for e in sl.elements})
    return (widths[0] if len(widths) == 1 and widths[0] else None), widths


def full_shape(value) -> tuple:
    """The shape of an array with its element type's shape appended (a ``wp.array`` of ``wp.vec3``:
    ``shape + (3,)``; numpy arrays and nested sequences: their shape)."""
    if hasattr(value, "ptr") and hasattr(value, "dtype"):
        return tuple(value.shape) + tuple(getattr(value.dtype, "_shape_", ()))
    return tuple(np.shape(value))


def _shape_text(shapes) -> str:
    return " or ".join(str(tuple(s)) for s in shapes)


def _check_array(label, arg, value, leading, trailing, kind, wp_dtype):
    """Validate an array (numpy or wp.array) against allowed leading shapes and a trailing shape."""
    where = f"term {label!r}: argument {arg!r}"
    if hasattr(value, "ptr") and hasattr(value, "dtype") and hasattr(value, "device"):  # wp.array
        dt = value.dtype
        dt_shape = tuple(getattr(dt, "_shape_", ()))
        full = full_shape(value)
        scalar = getattr(dt, "_wp_scalar_type_", None) if dt_shape else dt
        import warp as wp

        if kind == "f" and scalar is not wp.float32:
            raise TypeError(f"{where}: wp.array of dtype {type_name(dt)} must hold float32 (device arithmetic is float32)")
        if kind == "i" and scalar not in (wp.int32, wp.int64):
            raise TypeError(f"{where}: wp.array of dtype {type_name(dt)} must hold int32")
        if wp_dtype is not None and dt_shape and dt is not wp_dtype and dt_shape != tuple(trailing):
            raise TypeError(f"{where}: wp.array of dtype {type_name(dt)} does not match {type_name(wp_dtype)}")
    else:
        arr = np.asarray(value)
        if arr.dtype == object:
            raise TypeError(f"{where}: cannot read {type(value).__name__} as an array")
        if (kind == "f" and arr.dtype.kind != "f") or (kind == "i" and arr.dtype.kind not in "iu"):
            want = "a float" if kind == "f" else "an int"
            raise TypeError(f"{where}: expected {want} array, got dtype {arr.dtype}")
        full = tuple(arr.shape)
    trailing = tuple(trailing)
    n = len(trailing)
    if n and full[len(full) - n:] != trailing:
        raise ValueError(f"{where}: shape {full} must end in {trailing}; allowed shapes: {_shape_text([s + trailing for s in leading])}")
    lead = full[: len(full) - n] if n else full
    if lead not in [tuple(s) for s in leading]:
        raise ValueError(f"{where}: shape {full} does not fit; allowed shapes: {_shape_text([tuple(s) + trailing for s in leading])}")


def _check_value(label, arg, annotation, value, ref: BlockSlice, framed: bool):
    shape, kind = value_type_shape(annotation)
    where = f"term {label!r}: argument {arg!r}"
    if isinstance(value, BlockSlice):
        raise TypeError(f"{where} is a value ({type_name(annotation)}) but is bound to the block slice {value.describe()}")
    if isinstance(value, (bool, int, float, np.number)) and not isinstance(value, bool):
        if shape:
            raise TypeError(f"{where} is annotated {type_name(annotation)} (shape {shape}); a scalar {value!r} does not fit")
        if kind == "i" and not float(value).is_integer():
            raise TypeError(f"{where} is annotated {type_name(annotation)}; got {value!r}")
        return value
    if getattr(value, "_shape_", None) is not None and not hasattr(value, "ptr"):  # a Warp value
        if tuple(value._shape_) != shape:
            raise ValueError(f"{where} is annotated {type_name(annotation)} (shape {shape}); got a {type_name(type(value))}")
        return value
    if isinstance(value, (tuple, list)) and np.shape(value) == shape:
        return value
    _check_array(label, arg, value, _leading_shapes(ref, framed), shape, kind, annotation)
    return value


def _check_weight(label, weight, ref: BlockSlice, framed: bool, per_dof: bool):
    where = f"term {label!r}: weight"
    if isinstance(weight, PerInstance):
        B = ref.base.instances
        _check_array(label, "weight", weight.values, [(B,)], (), "f", None)
        arr = weight.values
        if not hasattr(arr, "ptr"):
            _nonneg(where, np.asarray(arr, dtype=np.float64))
        return
    if isinstance(weight, bool) or weight is None:
        raise TypeError(f"{where}: expected a number, an array or br.per_instance(...), got {weight!r}")
    if isinstance(weight, (int, float, np.number)):
        _nonneg(where, np.asarray(float(weight)))
        return
    count = None
    if per_dof and ref.kind == "tangent":
        count = sum(ref.owner.element_width(e) for e in ref.elements)
    _check_array(label, "weight", weight, _leading_shapes(ref, framed, count), (), "f", None)
    if not hasattr(weight, "ptr"):
        _nonneg(where, np.asarray(weight, dtype=np.float64))


def _nonneg(where, arr):
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{where}: must be finite and non-negative")
