"""Generated linearize code per residual term: evaluate r and its Jacobian rows into the term's slots.

For a term with sample widths summing to ``W`` and ``R`` rows, the body ``linearize_body_{tag}(i, s, ...)``
(a ``wp.func``) serves instance ``i``, sample ``s``: it builds the samples (state from the bound arrays,
zero perturbation), evaluates ``r``, takes its rows from in-kernel reverse-mode autodiff (``wp.grad``
of each row with respect to the perturbations; loops are unrolled, so autodiff is exact) or from the
term's ``@jacobian``, applies the weight and writes the slot ``J~^T J~ (W x W) | J~^T r~ (W) | r~ (R)``.
The term's own kernel ``linearize_{tag}`` (dim ``(E * Ts, B)``) calls it once per thread; the fused
kernel of a solver (``build_fused``) calls every term's body from one launch of dim ``(sum E * Ts, B)``.

Every value argument and the weight arrive as 3-D arrays ``(B or 1, Ts or 1, E or 1)`` of their type,
broadcast by ``min(index, shape - 1)``: a ``wp.array`` by reference, anything else copied once.
"""

from __future__ import annotations

import hashlib
import re
import warnings
from dataclasses import dataclass

import warp as wp

from ..samples import Body, Dof, Tangent
from ..terms import value_type_shape
from .source import load_module, register

# The Jacobian rows come from wp.grad in forward code: that is the point, not a mistake to warn about.
warnings.filterwarnings("ignore", message=r'grad\(\) call for function "_row\d+"')

_SAMPLE_STATE = {"twist": "wp.transform", "dof": "wp.float32", "tangent": "wp.float32", "free": "wp.float32"}
_WORK = "wp.array2d(dtype=wp.float32)"
_HEAD = ["import warp as wp", "from newton_branch.codegen.source import lookup", ""]


@dataclass(frozen=True)
class Signature:
    """The arguments of one term's body ``linearize_body_{tag}(i, s, *args)`` and kernel ``linearize_{tag}(*args)``.

    Attributes:
        tag: The term configuration (``tag_of``).
        args: ``(name, annotation source)`` in call order: ``work`` ``(B, words)``, ``slot0``, ``n_el``
            (elements ``E``), ``weight`` ``(B|1, Ts|1, E|1)``; per twist or dof sample ``state_<n>``
            ``(B, T, n_bodies|n_dofs)``, ``index_<n>`` ``(E,)``, ``frames_<n>`` ``(Ts,)``; per value
            ``arr_<n>`` ``(B|1, Ts|1, E|1)``.
        types: ``(alias, lookup key)`` of the registered types the annotations name.
    """

    tag: str
    args: tuple[tuple[str, str], ...]
    types: tuple[tuple[str, str], ...]


def residual_key(residual) -> str:
    """Stable across processes, different for different code under one name."""
    fn = residual.fn
    code = fn.__code__
    digest = hashlib.sha256(code.co_code + repr(code.co_consts).encode() + repr(code.co_names).encode())
    if residual.analytic is not None:
        digest.update(residual.analytic.__code__.co_code)
    return f"{fn.__module__}.{fn.__qualname__}.{digest.hexdigest()[:12]}"


def _type_ref(t, key: str, types: dict) -> str:
    """The source naming type ``t``: a Warp scalar, or an alias bound by ``lookup`` (recorded in
    ``types``, alias -> key). Aliases follow the key, so modules that combine terms can share them."""
    if t is float:
        return "wp.float32"
    if t is int:
        return "wp.int32"
    ref = f"{key}:{wp.types.type_repr(t)}"
    name = "_T_" + re.sub(r"\W", "_", ref)
    register(ref, t)
    _add_alias(types, name, ref)
    return name


def _add_alias(types: dict, name: str, ref: str) -> None:
    """Record alias ``name`` -> lookup key ``ref``; one alias naming two keys is an error."""
    if types.setdefault(name, ref) != ref:
        raise RuntimeError(f"linearize: type aliases {types[name]!r} and {ref!r} collide as {name}")


def _lookups(types) -> list[str]:
    return [f'{name} = lookup("{ref}")' for name, ref in types]


def signature(residual, sample_kinds: dict, widths: dict, tag: str) -> Signature:
    """The arguments of one term's linearize body and kernel (registers the value types they name)."""
    types = {}
    args = [("work", _WORK), ("slot0", "int"), ("n_el", "int"), ("weight", "wp.array3d(dtype=wp.float32)")]
    for n in residual.samples:
        if sample_kinds[n] in ("twist", "dof"):
            args.append((f"state_{n}", f"wp.array3d(dtype={_SAMPLE_STATE[sample_kinds[n]]})"))
            args.append((f"index_{n}", "wp.array(dtype=wp.int32)"))
            args.append((f"frames_{n}", "wp.array(dtype=wp.int32)"))
    for n in residual.values:
        args.append((f"arr_{n}", f"wp.array3d(dtype={_type_ref(residual.annotation(n), f'value_{n}', types)})"))
    return Signature(tag, tuple(args), tuple(types.items()))


def _kernel(name: str, sigs: list[Signature], fused: bool) -> list[str]:
    """Source lines of a kernel ``name`` calling ``linearize_body_{tag}`` of each signature, dim ``(n, B)``
    (instances vary fastest: a warp runs one sample of consecutive instances, whose slot words are
    adjacent in the instance-minor workspace).

    Not ``fused`` (one signature): the term's own arguments; thread ``(i, s)`` runs sample ``s`` (``n = E * Ts``).
    ``fused``: ``work`` once, then per term ``k`` its range end ``t{k}_end`` (exclusive, counted over all
    terms) and its other arguments prefixed ``t{k}_``; thread ``(i, s)`` runs the term whose range holds
    ``s``, at sample ``s`` minus the range's start (``n = t{last}_end``; threads past it do nothing).
    """
    params, lines, start = [f"work: {_WORK}"], ["    s, i = wp.tid()"], None
    for k, sig in enumerate(sigs):
        p = f"t{k}_" if fused else ""
        own = sig.args[1:]
        params += ([f"{p}end: int"] if fused else []) + [f"{p}{a}: {t}" for a, t in own]
        call = f"linearize_body_{sig.tag}(i, {'s' if start is None else f's - {start}'}, work, {', '.join(p + a for a, _ in own)})"
        if fused:
            lines += [f"    {'elif' if k else 'if'} s < {p}end:", f"        {call}"]
            start = f"{p}end"
        else:
            lines.append(f"    {call}")
    return ["", "", '@wp.kernel(module="unique")', f"def {name}({', '.join(params)}):"] + lines


def residual_func(residual, widths: dict):
    """The user's residual as a ``wp.func``, with ``br.Tangent`` annotations made concrete."""
    import types

    import warp as wp

    cache = residual.__dict__.setdefault("_wp_funcs", {})
    key = tuple(sorted(widths.items()))
    if key not in cache:
        fn = residual.fn
        copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
        ann = dict(getattr(fn, "__annotations__", {}))
        for name, t in residual.params:
            ann[name] = Tangent.struct(widths[name]) if t is Tangent else t
        ann["return"] = residual.return_type
        copy.__annotations__ = ann
        copy.__qualname__ = fn.__qualname__
        copy.__module__ = fn.__module__
        cache[key] = wp.func(copy)
    return cache[key]


def generate(residual, sample_kinds: dict, widths: dict, tag: str) -> str:
    """Source of the linearize module of one term (``sample_kinds``/``widths`` per sample parameter):
    ``linearize_body_{tag}`` (``wp.func``) and the kernel ``linearize_{tag}`` calling it."""
    R = residual.rows
    W = sum(widths[n] for n in residual.samples)
    sig = signature(residual, sample_kinds, widths, tag)
    head = list(_HEAD)
    res_key = f"res:{residual_key(residual)}:{tag}"
    head.append(f'_residual = lookup("{res_key}")')
    if residual.analytic is not None:
        head.append(f'_jacobian = lookup("jac:{residual_key(residual)}:{tag}")')
    types = dict(sig.types)
    structs, vtypes = {}, {}
    for n, t in residual.params:
        if n in residual.samples:
            if t is Body:
                structs[n] = "_Body"
            elif t is Dof:
                structs[n] = "_Dof"
            else:
                structs[n] = _type_ref(Tangent.struct(widths[n]), f"tangent{widths[n]}", types)
        else:
            vtypes[n] = _type_ref(t, f"value_{n}", types)
    head += _lookups(types.items())
    head.append('_Body = lookup("struct:Body")')
    head.append('_Dof = lookup("struct:Dof")')
    register("struct:Body", Body)
    register("struct:Dof", Dof)
    head.append(f"_J = wp.types.matrix(shape=({R}, {W}), dtype=wp.float32)")
    head.append(f"_RV = wp.types.vector(length={R}, dtype=wp.float32)")
    perturb_type = {}
    for n in residual.samples:
        k = sample_kinds[n]
        perturb_type[n] = "wp.spatial_vector" if k == "twist" else ("wp.float32" if k == "dof" else f"wp.types.vector(length={widths[n]}, dtype=wp.float32)")
        if k in ("tangent", "free"):
            head.append(f"_P_{n} = wp.types.vector(length={widths[n]}, dtype=wp.float32)")
            perturb_type[n] = f"_P_{n}"
    # _eval(perturbations..., states..., values...) -> _RV
    args = [f"v_{n}: {perturb_type[n]}" for n in residual.samples]
    args += [f"st_{n}: {_SAMPLE_STATE[sample_kinds[n]]}" for n in residual.samples]
    args += [f"{n}: {vtypes[n]}" for n in residual.values]
    call_args = ", ".join([f"v_{n}" for n in residual.samples] + [f"st_{n}" for n in residual.samples] + list(residual.values))
    samples = []  # build each sample struct from its state and perturbation
    for n in residual.samples:
        samples.append(f"    {n} = {structs[n]}()")
        if sample_kinds[n] == "twist":
            samples.append(f"    {n}.pose = st_{n}")
        elif sample_kinds[n] == "dof":
            samples.append(f"    {n}.q = st_{n}")
        samples.append(f"    {n}.value = v_{n}")
    body = ["", "", "@wp.func", f"def _eval({', '.join(args)}) -> _RV:"] + samples
    res_call = ", ".join(n for n, _ in residual.params)
    body.append(f"    r = _residual({res_call})")
    body.append("    return _RV(" + (", ".join(f"r[{k}]" for k in range(R)) if R > 1 or value_type_shape(residual.return_type)[0] else "r") + ")")
    for k in range(R):
        body += ["", "", "@wp.func", f"def _row{k}({', '.join(args)}) -> wp.float32:", f"    return _eval({call_args})[{k}]"]
    if residual.analytic is not None:
        body += ["", "", "@wp.func", f"def _rows({', '.join(args)}) -> _J:"] + samples
        body.append(f"    j = _jacobian({res_call})")
        if R == 1 and W == 1:
            body.append("    return _J(j)")
        elif R == 1:
            body.append("    return _J(" + ", ".join(f"j[{c}]" for c in range(W)) + ")")
        else:
            body.append("    return _J(j)")
    # the body: thread (i, s) of the term; values are read into val_<n> (no clash with the locals)
    params = ", ".join(f"{a}: {t}" for a, t in sig.args)
    k = ["", "", "@wp.func", f"def linearize_body_{tag}(i: int, s: int, {params}):",
         "    fi = s // n_el", "    e = s - fi * n_el"]
    for n in residual.samples:
        kind = sample_kinds[n]
        if kind in ("twist", "dof"):
            k.append(f"    st_{n} = state_{n}[i, frames_{n}[fi], index_{n}[e]]")
        else:
            k.append(f"    st_{n} = wp.float32(0.0)")
        k.append(f"    v_{n} = {perturb_type[n]}()" if kind != "dof" else f"    v_{n} = wp.float32(0.0)")
    for n in residual.values:
        k.append(f"    val_{n} = arr_{n}[wp.min(i, arr_{n}.shape[0] - 1), wp.min(fi, arr_{n}.shape[1] - 1), wp.min(e, arr_{n}.shape[2] - 1)]")
    k.append("    w = weight[wp.min(i, weight.shape[0] - 1), wp.min(fi, weight.shape[1] - 1), wp.min(e, weight.shape[2] - 1)]")
    all_args = ", ".join([f"v_{n}" for n in residual.samples] + [f"st_{n}" for n in residual.samples] + [f"val_{n}" for n in residual.values])
    k.append(f"    r = _eval({all_args}) * w")
    if residual.analytic is not None:
        k.append(f"    J = _rows({all_args}) * w")
    else:
        k.append("    J = _J()")
        n_args = len(residual.samples) * 2 + len(residual.values)
        for row in range(R):
            outs = ", ".join(f"a{row}_{j}" for j in range(n_args))
            k.append(f"    {outs}, = wp.grad(_row{row})({all_args})" if n_args == 1 else f"    {outs} = wp.grad(_row{row})({all_args})")
            col = 0
            for j, n in enumerate(residual.samples):
                wdt = widths[n]
                if sample_kinds[n] == "dof":
                    k.append(f"    J[{row}, {col}] = a{row}_{j} * w")
                else:
                    for c in range(wdt):
                        k.append(f"    J[{row}, {col + c}] = a{row}_{j}[{c}] * w")
                col += wdt
    k.append(f"    base = slot0 + s * {W * W + W + R}")
    k.append("    H = wp.transpose(J) @ J")
    k.append("    g = wp.transpose(J) @ r")
    k.append(f"    for a in range({W}):")
    k.append(f"        for b in range({W}):")
    k.append(f"            work[i, base + a * {W} + b] = H[a, b]")
    k.append(f"        work[i, base + {W * W} + a] = g[a]")
    k.append(f"    for a in range({R}):")
    k.append(f"        work[i, base + {W * W + W} + a] = r[a]")
    k += _kernel(f"linearize_{tag}", [sig], fused=False)
    register(res_key, residual_func(residual, widths))
    if residual.analytic is not None:
        register(f"jac:{residual_key(residual)}:{tag}", _analytic_func(residual, widths))
    return "\n".join(head + body + k) + "\n"


def generate_fused(sigs: list[Signature]) -> str:
    """Source of the module of ``linearize_fused``: one kernel over every term (``_kernel``, several
    signatures), calling the bodies the terms' modules registered (``build``). The text depends on
    the terms' configurations and order only, not on their sizes (the range ends are arguments)."""
    if not sigs:
        raise ValueError("linearize: a fused kernel needs at least one term")
    types = {}
    for sig in sigs:
        for name, ref in sig.types:
            _add_alias(types, name, ref)
    head = list(_HEAD) + _lookups(types.items())
    head += [f'linearize_body_{tag} = lookup("body:{tag}")' for tag in dict.fromkeys(sig.tag for sig in sigs)]
    return "\n".join(head + _kernel("linearize_fused", list(sigs), fused=True)) + "\n"


def fused_inputs(work, terms) -> list:
    """Inputs of ``linearize_fused`` from ``(inputs, n)`` per term: its own kernel's inputs
    ``[work, slot0, n_el, ...]`` (``Signature.args`` order) and its sample count ``n = E * Ts``."""
    out, end = [work], 0
    for inputs, n in terms:
        end += n
        out += [end] + list(inputs[1:])
    return out


def _analytic_func(residual, widths):
    import types

    import warp as wp

    fn = residual.analytic
    copy = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__, fn.__defaults__, fn.__closure__)
    ann = dict(getattr(fn, "__annotations__", {}))
    for name, t in residual.params:
        ann[name] = Tangent.struct(widths[name]) if t is Tangent else t
    copy.__annotations__ = ann
    copy.__module__ = fn.__module__
    return wp.func(copy)


def tag_of(residual, sample_kinds: dict, widths: dict) -> str:
    """Short name of a term configuration (sample kinds and widths)."""
    text = repr((residual_key(residual), sorted(sample_kinds.items()), sorted(widths.items())))
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def build(residual, sample_kinds: dict, widths: dict, tag: str):
    """The linearize kernel of one term (generated, written to the cache, imported) and its source;
    its body is registered as ``body:{tag}`` for ``build_fused``."""
    text = generate(residual, sample_kinds, widths, tag)
    module = load_module(f"linearize_{residual.name}", text)
    register(f"body:{tag}", getattr(module, f"linearize_body_{tag}"))
    return getattr(module, f"linearize_{tag}"), text


def build_fused(sigs: list[Signature]):
    """The fused linearize kernel of terms already built (``build``), in this order, and its source."""
    text = generate_fused(sigs)
    return load_module("linearize_fused", text).linearize_fused, text
