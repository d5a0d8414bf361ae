"""One generated kernel per residual term: evaluate r and its Jacobian rows into the term's slots.

For a term with sample widths summing to ``W`` and ``R`` rows, thread ``(instance i, sample s)``
builds the samples (state from the bound arrays, zero perturbation), evaluates ``r``, takes its
rows from in-kernel reverse-mode autodiff (``wp.grad`` of each row with respect to the
perturbations; loops are unrolled, so autodiff is exact) or from the term's ``@jacobian``, applies
the weight and writes the slot ``J~^T J~ (W x W) | J~^T r~ (W) | r~ (R)``.

Every value argument and the weight arrive as 3-D arrays ``(B or 1, Ts or 1, E or 1)`` of their type,
broadcast by ``min(index, shape - 1)``: a ``wp.array`` by reference, anything else copied once.
"""

from __future__ import annotations

import hashlib
import warnings

import warp as wp

from ..samples import Body, Dof, Tangent
from ..terms import value_type_shape
from .source import load_module, register

# The Jacobian rows come from wp.grad in forward code: that is the point, not a mistake to warn about.
warnings.filterwarnings("ignore", message=r'grad\(\) call for function "_row\d+"')

_SAMPLE_STATE = {"twist": "wp.transform", "dof": "wp.float32", "tangent": "wp.float32", "free": "wp.float32"}


def residual_key(residual) -> str:
    """Stable across processes, different for different code under one name."""
    fn = residual.fn
    code = fn.__code__
    digest = hashlib.sha256(code.co_code + repr(code.co_consts).encode() + repr(code.co_names).encode())
    if residual.analytic is not None:
        digest.update(residual.analytic.__code__.co_code)
    return f"{fn.__module__}.{fn.__qualname__}.{digest.hexdigest()[:12]}"


def _type_ref(t, key: str, lines: list) -> str:
    if t is float:
        return "wp.float32"
    if t is int:
        return "wp.int32"
    name = f"_T_{key}"
    ref = f"{key}:{wp.types.type_repr(t)}"
    register(ref, t)
    lines.append(f'{name} = lookup("{ref}")')
    return name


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
    """Source of the linearize module of one term (``sample_kinds``/``widths`` per sample parameter)."""
    R = residual.rows
    W = sum(widths[n] for n in residual.samples)
    head = ["import warp as wp", "from newton_branch.codegen.source import lookup", ""]
    res_key = f"res:{residual_key(residual)}:{tag}"
    head.append(f'_residual = lookup("{res_key}")')
    if residual.analytic is not None:
        head.append(f'_jacobian = lookup("jac:{residual_key(residual)}:{tag}")')
    structs, vtypes = {}, {}
    for n, t in residual.params:
        if n in residual.samples:
            if t is Body:
                structs[n] = "_Body"
            elif t is Dof:
                structs[n] = "_Dof"
            else:
                structs[n] = _type_ref(Tangent.struct(widths[n]), f"tangent{widths[n]}", head)
        else:
            vtypes[n] = _type_ref(t, f"value_{n}", head)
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
    # kernel
    kargs = ["work: wp.array2d(dtype=wp.float32)", "slot0: int", "n_el: int", "weight: wp.array3d(dtype=wp.float32)"]
    for n in residual.samples:
        if sample_kinds[n] in ("twist", "dof"):
            kargs.append(f"state_{n}: wp.array3d(dtype={_SAMPLE_STATE[sample_kinds[n]]})")
            kargs.append(f"index_{n}: wp.array(dtype=wp.int32)")
            kargs.append(f"frames_{n}: wp.array(dtype=wp.int32)")
    for n in residual.values:
        kargs.append(f"arr_{n}: wp.array3d(dtype={vtypes[n]})")
    k = ["", "", '@wp.kernel(module="unique")', f"def linearize_{tag}({', '.join(kargs)}):",
         "    i, s = wp.tid()", "    fi = s // n_el", "    e = s - fi * n_el"]
    for n in residual.samples:
        kind = sample_kinds[n]
        if kind in ("twist", "dof"):
            k.append(f"    st_{n} = state_{n}[i, frames_{n}[fi], index_{n}[e]]")
        else:
            k.append(f"    st_{n} = wp.float32(0.0)")
        k.append(f"    v_{n} = {perturb_type[n]}()" if kind != "dof" else f"    v_{n} = wp.float32(0.0)")
    for n in residual.values:
        k.append(f"    {n} = arr_{n}[wp.min(i, arr_{n}.shape[0] - 1), wp.min(fi, arr_{n}.shape[1] - 1), wp.min(e, arr_{n}.shape[2] - 1)]")
    k.append("    w = weight[wp.min(i, weight.shape[0] - 1), wp.min(fi, weight.shape[1] - 1), wp.min(e, weight.shape[2] - 1)]")
    all_args = ", ".join([f"v_{n}" for n in residual.samples] + [f"st_{n}" for n in residual.samples] + list(residual.values))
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
    register(res_key, residual_func(residual, widths))
    if residual.analytic is not None:
        register(f"jac:{residual_key(residual)}:{tag}", _analytic_func(residual, widths))
    return "\n".join(head + body + k) + "\n"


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
    """The linearize kernel of one term (generated, written to the cache, imported)."""
    text = generate(residual, sample_kinds, widths, tag)
    module = load_module(f"linearize_{residual.name}", text)
    return getattr(module, f"linearize_{tag}"), text
