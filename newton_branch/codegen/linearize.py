"""Generated linearize code: evaluate every residual term and its Jacobian rows into the term's slots.

One module per solver (``module``). For a term with sample widths summing to ``W`` and ``R`` rows, the body
``linearize_body_{tag}(i, s, ...)`` (a ``wp.func``: instance ``i``, sample ``s``) builds the samples (zero
perturbation), evaluates ``r``, takes its rows from in-kernel reverse-mode autodiff (``wp.grad`` per row; loops
are unrolled, so autodiff is exact) or the term's ``@jacobian``, applies the weight and writes the slot
``J~^T J~ (W x W) | J~^T r~ (W) | r~ (R)``. ``linearize_{tag}`` (dim ``(E * Ts, B)``) calls it per thread;
``linearize_fused`` calls every term's body from one launch of dim ``(sum E * Ts, B)``.

Values and the weight arrive as 3-D arrays ``(B or 1, Ts or 1, E or 1)`` of their type, broadcast by
``min(index, shape - 1)``: a ``wp.array`` by reference, anything else copied once. The module imports each
residual from its defining module, so the file imports on its own in a fresh process; a residual of
``__main__`` or of a function goes through ``registered(key)`` instead (the header says so).
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import types
import warnings
from dataclasses import dataclass

import warp as wp

from ..problem.samples import Tangent
from ..problem.terms import value_type_shape
from .writer import Provenance, Writer, write_module

# The Jacobian rows come from wp.grad in forward code: that is the point, not a mistake to warn about.
warnings.filterwarnings("ignore", message=r'grad\(\) call for function "_row\d+_\w+"')

_SAMPLE_STATE = {"twist": "wp.transform", "dof": "wp.float32", "tangent": "wp.float32", "free": "wp.float32"}
_WORK = "wp.array2d(dtype=wp.float32)"
_unimportable: dict = {}  # key -> Residual, for residuals no fresh process can import (see the module docstring)


@dataclass(frozen=True)
class TermConfig:
    """One residual term as the generator sees it: the residual, its samples' kinds and widths.

    Attributes:
        residual: The ``br.Residual``.
        kinds: Sample parameter -> ``"twist"``, ``"dof"``, ``"tangent"`` or ``"free"``.
        widths: Sample parameter -> coordinates (1 for a dof, 6 for a twist).
    """

    residual: object
    kinds: tuple
    widths: tuple

    @staticmethod
    def of(residual, kinds: dict, widths: dict) -> TermConfig:
        return TermConfig(residual, tuple(sorted(kinds.items())), tuple(sorted(widths.items())))

    @functools.cached_property
    def tag(self) -> str:
        """Short name of the configuration (the residual's code, sample kinds and widths)."""
        text = repr((residual_key(self.residual), self.kinds, self.widths))
        return hashlib.sha256(text.encode()).hexdigest()[:10]

    @property
    def kind(self) -> dict:
        return dict(self.kinds)

    @property
    def width(self) -> dict:
        return dict(self.widths)

    def args(self) -> list[tuple[str, str]]:
        """``(name, annotation source)`` of the body and kernel in call order: ``work`` ``(B, words)``,
        ``slot0``, ``n_el`` (elements ``E``), ``weight`` ``(B|1, Ts|1, E|1)``; per twist or dof sample
        ``state_<n>`` ``(B, T, n_bodies|n_dofs)``, ``index_<n>`` ``(E,)``, ``frames_<n>`` ``(Ts,)``; per
        value ``arr_<n>`` ``(B|1, Ts|1, E|1)``."""
        res, kinds = self.residual, self.kind
        args = [("work", _WORK), ("slot0", "int"), ("n_el", "int"), ("weight", "wp.array3d(dtype=wp.float32)")]
        for n in res.samples:
            if kinds[n] in ("twist", "dof"):
                args += [(f"state_{n}", f"wp.array3d(dtype={_SAMPLE_STATE[kinds[n]]})"), (f"index_{n}", "wp.array(dtype=wp.int32)"),
                         (f"frames_{n}", "wp.array(dtype=wp.int32)")]
        for n in res.values:
            args.append((f"arr_{n}", f"wp.array3d(dtype={type_source(res.annotation(n))})"))
        return args


def residual_key(residual) -> str:
    """Stable across processes, different for different code under one name."""
    fn = residual.fn
    code = fn.__code__
    digest = hashlib.sha256(code.co_code + repr(code.co_consts).encode() + repr(code.co_names).encode())
    if residual.analytic is not None:
        digest.update(residual.analytic.__code__.co_code)
    return f"{fn.__module__}.{fn.__qualname__}.{digest.hexdigest()[:12]}"


@functools.cache
def _warp_type_names() -> dict:
    """Warp's named value types by identity (shortest name first: ``vec3`` before ``vec3f``)."""
    out = {}
    for name in sorted(dir(wp), key=lambda n: (len(n), n)):
        t = getattr(wp, name)
        if isinstance(t, type) and getattr(t, "_wp_scalar_type_", None) is not None:
            out.setdefault(id(t), name)
    return out


def type_source(t) -> str:
    """Source text naming the Warp value type ``t`` (``wp.vec3``, ``wp.float32``, a vector expression)."""
    if t is float:
        return "wp.float32"
    if t is int:
        return "wp.int32"
    if t in (wp.float32, wp.float64, wp.int32, wp.int64, wp.uint32, wp.float16, wp.int8, wp.uint8, wp.int16, wp.uint16, wp.uint64):
        return f"wp.{t.__name__}"
    name = _warp_type_names().get(id(t))
    if name is not None:
        return f"wp.{name}"
    shape, scalar = t._shape_, wp.types.type_repr(t._wp_scalar_type_)
    if len(shape) == 1:
        return f"wp.types.vector(length={shape[0]}, dtype=wp.{scalar})"
    return f"wp.types.matrix(shape={tuple(shape)}, dtype=wp.{scalar})"


def _reference(residual) -> tuple[str, str] | None:
    """``(module, qualified name)`` that a fresh process can import ``residual`` from, else ``None``."""
    fn = residual.fn
    module, qualname = fn.__module__, fn.__qualname__
    if module == "__main__" or "<locals>" in qualname:
        return None
    try:
        obj = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        return None
    return (module, qualname) if obj is residual else None


def registered(key: str):
    """The residual handed over for ``key`` (residuals no fresh process can import)."""
    return _unimportable[key]


def residual_func(residual, widths: dict):
    """The user's residual as a ``wp.func``, with ``br.Tangent`` annotations made concrete (cached)."""
    return _concrete(residual, residual.fn, widths, residual.return_type, "_wp_funcs")


def jacobian_func(residual, widths: dict):
    """The residual's ``@jacobian`` rows as a ``wp.func`` (cached), ``br.Tangent`` made concrete."""
    return _concrete(residual, residual.analytic, widths, None, "_wp_jacobians")


def _concrete(residual, fn, widths: dict, returns, slot: str):
    cache = residual.__dict__.setdefault(slot, {})
    key = tuple(sorted(widths.items()))
    if key not in cache:
        copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
        ann = dict(getattr(fn, "__annotations__", {}))
        for name, t in residual.params:
            ann[name] = Tangent.struct(widths[name]) if t is Tangent else t
        if returns is not None:
            ann["return"] = returns
        copy.__annotations__ = ann
        copy.__qualname__ = fn.__qualname__
        copy.__module__ = fn.__module__
        cache[key] = wp.func(copy)
    return cache[key]


def head(w: Writer, configs: list[TermConfig]) -> list[str]:
    """Imports, the residuals by reference and each configuration's register types; returns the
    header notes (residuals that could not be imported by reference)."""
    w("import warp as wp", "", "from newton_branch.codegen.linearize import jacobian_func, registered, residual_func",
      "from newton_branch.problem.samples import Body, Dof, Tangent", "")
    notes, terms = [], {}  # residual key -> its alias in the text
    for cfg in configs:
        res = cfg.residual
        key = residual_key(res)
        if key in terms:
            continue
        alias = terms[key] = f"_term{len(terms)}"
        ref = _reference(res)
        if ref is None:
            _unimportable[key] = res
            w(f'{alias} = registered("{key}")  # {res.name}: not importable by a fresh process')
            notes.append(f"residual {res.name!r} ({res.fn.__module__}.{res.fn.__qualname__}) is not importable: this file imports "
                         f"only in the process that generated it")
        else:
            w(f"import {ref[0]} as _module{len(terms) - 1}", f"{alias} = _module{len(terms) - 1}.{ref[1]}")
    for cfg in dict((c.tag, c) for c in configs).values():
        res, tag, widths = cfg.residual, cfg.tag, cfg.width
        alias = terms[residual_key(res)]
        R, W = res.rows, sum(widths[n] for n in res.samples)
        w("", f"_residual_{tag} = residual_func({alias}, {widths!r})")
        if res.analytic is not None:
            w(f"_jacobian_{tag} = jacobian_func({alias}, {widths!r})")
        w(f"_J_{tag} = wp.types.matrix(shape=({R}, {W}), dtype=wp.float32)",
          f"_RV_{tag} = wp.types.vector(length={R}, dtype=wp.float32)")
        for n in res.samples:
            if cfg.kind[n] in ("tangent", "free"):
                w(f"_P_{tag}_{n} = wp.types.vector(length={widths[n]}, dtype=wp.float32)",
                  f"_S_{tag}_{n} = Tangent.struct({widths[n]})")
    return notes


def _perturbation(cfg: TermConfig, n: str) -> str:
    kind = cfg.kind[n]
    return "wp.spatial_vector" if kind == "twist" else ("wp.float32" if kind == "dof" else f"_P_{cfg.tag}_{n}")


def _samples(w: Writer, cfg: TermConfig) -> None:
    """Each sample struct from its state and perturbation."""
    for n in cfg.residual.samples:
        kind = cfg.kind[n]
        w(f"{n} = {'Body' if kind == 'twist' else 'Dof' if kind == 'dof' else f'_S_{cfg.tag}_{n}'}()")
        if kind == "twist":
            w(f"{n}.pose = st_{n}")
        elif kind == "dof":
            w(f"{n}.q = st_{n}")
        w(f"{n}.value = v_{n}")


def term_params(cfg: TermConfig) -> tuple[str, list[str]]:
    """The parameter list of a configuration's ``_eval``/``_row``/``_rows`` functions (perturbations,
    states, values) and their names in call order."""
    res = cfg.residual
    params = [f"v_{n}: {_perturbation(cfg, n)}" for n in res.samples]
    params += [f"st_{n}: {_SAMPLE_STATE[cfg.kind[n]]}" for n in res.samples]
    params += [f"{n}: {type_source(res.annotation(n))}" for n in res.values]
    names = [f"v_{n}" for n in res.samples] + [f"st_{n}" for n in res.samples] + list(res.values)
    return ", ".join(params), names


def eval_functions(w: Writer, cfg: TermConfig) -> None:
    """The functions of one term configuration: ``_eval_{tag}`` (the residual as a vector), a
    ``_row{k}_{tag}`` per row (what ``wp.grad`` differentiates) and ``_rows_{tag}`` (analytic rows)."""
    res, tag, widths = cfg.residual, cfg.tag, cfg.width
    R, W = res.rows, sum(widths[n] for n in res.samples)
    params, names = term_params(cfg)
    call = ", ".join(n for n, _ in res.params)
    with w.definition("@wp.func", f"_eval_{tag}({params}) -> _RV_{tag}"):
        _samples(w, cfg)
        w(f"r = _residual_{tag}({call})")
        vector = R > 1 or value_type_shape(res.return_type)[0]
        w(f"return _RV_{tag}(" + (", ".join(f"r[{k}]" for k in range(R)) if vector else "r") + ")")
    for k in range(R):
        with w.definition("@wp.func", f"_row{k}_{tag}({params}) -> wp.float32"):
            w(f"return _eval_{tag}({', '.join(names)})[{k}]")
    if res.analytic is not None:
        with w.definition("@wp.func", f"_rows_{tag}({params}) -> _J_{tag}"):
            _samples(w, cfg)
            w(f"j = _jacobian_{tag}({call})")
            if R == 1 and W > 1:
                w(f"return _J_{tag}(" + ", ".join(f"j[{c}]" for c in range(W)) + ")")
            else:
                w(f"return _J_{tag}(j)")


def jacobian_lines(w: Writer, cfg: TermConfig, values: str) -> None:
    """``J`` (``R x W``, weighted by ``w``) of a configuration at the arguments ``values``: the
    ``@jacobian`` rows, or one ``wp.grad`` per row with respect to the perturbations."""
    res, tag, widths = cfg.residual, cfg.tag, cfg.width
    if res.analytic is not None:
        w(f"J = _rows_{tag}({values}) * w")
        return
    w(f"J = _J_{tag}()")
    n_args = len(res.samples) * 2 + len(res.values)
    for row in range(res.rows):
        outs = ", ".join(f"a{row}_{j}" for j in range(n_args))
        w(f"{outs}{',' if n_args == 1 else ''} = wp.grad(_row{row}_{tag})({values})")
        col = 0
        for j, n in enumerate(res.samples):
            if cfg.kind[n] == "dof":
                w(f"J[{row}, {col}] = a{row}_{j} * w")
            else:
                w(*(f"J[{row}, {col + c}] = a{row}_{j}[{c}] * w" for c in range(widths[n])))
            col += widths[n]


def _term(w: Writer, cfg: TermConfig) -> None:
    """The functions of one term configuration (``eval_functions``) and the body ``linearize_body_{tag}``."""
    res, tag, widths = cfg.residual, cfg.tag, cfg.width
    R, W = res.rows, sum(widths[n] for n in res.samples)
    eval_functions(w, cfg)
    args = ", ".join(f"{a}: {t}" for a, t in cfg.args())
    with w.definition("@wp.func", f"linearize_body_{tag}(i: int, s: int, {args})",
                      f"Term {res.name!r}: instance i, sample s (element s % n_el of frame s // n_el) into its slot."):
        w("fi = s // n_el", "e = s - fi * n_el")
        for n in res.samples:
            kind = cfg.kind[n]
            w(f"st_{n} = state_{n}[i, frames_{n}[fi], index_{n}[e]]" if kind in ("twist", "dof") else f"st_{n} = wp.float32(0.0)")
            w(f"v_{n} = {_perturbation(cfg, n)}()" if kind != "dof" else f"v_{n} = wp.float32(0.0)")
        for n in res.values:
            w(f"val_{n} = arr_{n}[wp.min(i, arr_{n}.shape[0] - 1), wp.min(fi, arr_{n}.shape[1] - 1), wp.min(e, arr_{n}.shape[2] - 1)]")
        w("w = weight[wp.min(i, weight.shape[0] - 1), wp.min(fi, weight.shape[1] - 1), wp.min(e, weight.shape[2] - 1)]")
        values = ", ".join([f"v_{n}" for n in res.samples] + [f"st_{n}" for n in res.samples] + [f"val_{n}" for n in res.values])
        w(f"r = _eval_{tag}({values}) * w")
        jacobian_lines(w, cfg, values)
        w(f"base = slot0 + s * {W * W + W + R}", "H = wp.transpose(J) @ J", "g = wp.transpose(J) @ r")
        with w.block(f"for a in range({W}):"):
            with w.block(f"for b in range({W}):"):
                w(f"work[i, base + a * {W} + b] = H[a, b]")
            w(f"work[i, base + {W * W} + a] = g[a]")
        with w.block(f"for a in range({R}):"):
            w(f"work[i, base + {W * W + W} + a] = r[a]")


def _kernel(w: Writer, name: str, configs: list[TermConfig], fused: bool) -> None:
    """A kernel ``name`` calling ``linearize_body_{tag}`` of each configuration, dim ``(n, B)``
    (instances vary fastest: a warp runs one sample of consecutive instances, whose slot words are
    adjacent in the instance-minor workspace).

    Not ``fused`` (one term): the term's own arguments; thread ``(i, s)`` runs sample ``s`` (``n = E * Ts``).
    ``fused``: ``work`` once, then per term ``k`` its range end ``t{k}_end`` (exclusive, counted over all
    terms) and its other arguments prefixed ``t{k}_``; thread ``(i, s)`` runs the term whose range holds
    ``s``, at sample ``s`` minus the range's start (``n = t{last}_end``; threads past it do nothing).
    """
    params, calls, start = [f"work: {_WORK}"], [], None
    for k, cfg in enumerate(configs):
        p = f"t{k}_" if fused else ""
        own = cfg.args()[1:]
        params += ([f"{p}end: int"] if fused else []) + [f"{p}{a}: {t}" for a, t in own]
        calls.append((f"{p}end", f"linearize_body_{cfg.tag}(i, {'s' if start is None else f's - {start}'}, work, "
                                 f"{', '.join(p + a for a, _ in own)})"))
        start = f"{p}end"
    with w.definition('@wp.kernel(module="unique")', f"{name}({', '.join(params)})"):
        w("s, i = wp.tid()")
        for k, (end, call) in enumerate(calls):
            if fused:
                with w.block(f"{'elif' if k else 'if'} s < {end}:"):
                    w(call)
            else:
                w(call)


def module(configs: list[TermConfig], provenance: Provenance, term_kernels: bool = False):
    """Generate, write and import the linearize module of a solver's residual terms, in their order:
    every configuration's body and ``linearize_fused`` over all terms, and with ``term_kernels`` each
    configuration's own kernel ``linearize_{tag}`` too (a separate module: tests compare the two).
    Returns the ``GeneratedFile``; its text depends on the terms' configurations and order only, not on
    their sizes (element counts and range ends are arguments)."""
    if not configs:
        raise ValueError("linearize: a linearize module needs at least one residual term")
    w = Writer()
    notes = head(w, configs)
    unique = list(dict((c.tag, c) for c in configs).values())
    for cfg in unique:
        _term(w, cfg)
    if term_kernels:
        for cfg in unique:
            _kernel(w, f"linearize_{cfg.tag}", [cfg], fused=False)
    _kernel(w, "linearize_fused", list(configs), fused=True)
    what = ", ".join(f"{c.residual.name} ({', '.join(f'{n}: {k}' for n, k in c.kinds)})" for c in configs)
    prov = Provenance(__name__, "linearize", provenance.order, provenance.fronts, provenance.classes,
                      notes=(f"terms: {what}", *notes))
    return write_module(prov, w.text())


def fused_inputs(work, terms) -> list:
    """Inputs of ``linearize_fused`` from ``(inputs, n)`` per term: its own kernel's inputs
    ``[work, slot0, n_el, ...]`` (``TermConfig.args`` order) and its sample count ``n = E * Ts``."""
    out, end = [work], 0
    for inputs, n in terms:
        end += n
        out += [end] + list(inputs[1:])
    return out
