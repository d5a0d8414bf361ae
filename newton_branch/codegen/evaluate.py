"""Generated evaluation code: residual terms' weighted residual vector and their Jacobian rows in a dense
layout, for an optimizer that keeps its own residual vector (Newton's IK: costs, acceptance, its Jacobians).

One module per list of term configurations (``TermConfig``; the text depends on them and their order only).
Thread ``(s, i)``: instance ``i``, item ``s`` over all terms (term ``k`` owns items below ``t{k}_end``).

* ``evaluate_fused(out, problem, ...)``: ``out[i, row[e] + a] = w_e r_a``; each sample is built at a detached
  copy of its state plus the perturbation to the state, so ``wp.Tape`` autodiff of the launch gives the rows.
* ``jacobian_fused(jac, problem, S, affects, ...)``: ``jac[i, row[e] + a, d]`` per dof column ``d`` (a twist
  sample's rows times the motion subspace ``S[i, d]`` of each dof that moves its body); others left as they are.

Arguments per term ``k`` (prefix ``t{k}_``): ``end``, ``row`` ``(E,)``, ``weight`` ``(P|1, E|1)``; per sample
``state_<n>`` ``(B, n)`` (poses or coordinates), ``index_<n>``, ``column_<n>`` ``(E,)``; per value ``arr_<n>``
``(P|1, E|1)``. Values and weights are read at row ``problem[i]`` (clamped: one row is shared).
"""

from __future__ import annotations

from .linearize import _SAMPLE_STATE, TermConfig, eval_functions, head, jacobian_lines, type_source
from .writer import Provenance, Writer, write_module

SAMPLE_KINDS = ("twist", "dof")


def _args(cfg: TermConfig, jacobian: bool) -> list[tuple[str, str]]:
    """``(name, annotation)`` of a configuration's own arguments (the kernel prefixes them ``t{k}_``)."""
    res, kinds = cfg.residual, cfg.kind
    args = [("end", "int"), ("row", "wp.array(dtype=wp.int32)"), ("weight", "wp.array2d(dtype=wp.float32)")]
    for n in res.samples:
        args += [(f"state_{n}", f"wp.array2d(dtype={_SAMPLE_STATE[kinds[n]]})"), (f"index_{n}", "wp.array(dtype=wp.int32)")]
        if jacobian:
            args.append((f"column_{n}", "wp.array(dtype=wp.int32)"))
    args += [(f"arr_{n}", f"wp.array2d(dtype={type_source(res.annotation(n))})") for n in res.values]
    return args


_EVALUATE_HEAD = [("out", "wp.array2d(dtype=wp.float32)")]
_JACOBIAN_HEAD = [("jac", "wp.array3d(dtype=wp.float32)"), ("S", "wp.array2d(dtype=wp.spatial_vector)"),
                  ("affects", "wp.array2d(dtype=wp.int32)")]


def _item(w: Writer, cfg: TermConfig, detach: bool) -> str:
    """Lines reading item ``e`` of instance ``i``: states, perturbations, values, weight ``w``; returns
    the argument list of ``_eval``."""
    res = cfg.residual
    for n in res.samples:
        w(f"x_{n} = state_{n}[i, index_{n}[e]]")
        if cfg.kind[n] == "twist":
            w(f"st_{n} = detached_pose(x_{n})" if detach else f"st_{n} = x_{n}",
              f"v_{n} = twist_delta(st_{n}, x_{n})" if detach else f"v_{n} = wp.spatial_vector()")
        else:
            w(f"st_{n} = detached_scalar(x_{n})" if detach else f"st_{n} = x_{n}",
              f"v_{n} = x_{n} - st_{n}" if detach else f"v_{n} = wp.float32(0.0)")
    for n in res.values:
        w(f"val_{n} = arr_{n}[wp.min(pi, arr_{n}.shape[0] - 1), wp.min(e, arr_{n}.shape[1] - 1)]")
    w("w = weight[wp.min(pi, weight.shape[0] - 1), wp.min(e, weight.shape[1] - 1)]")
    return ", ".join([f"v_{n}" for n in res.samples] + [f"st_{n}" for n in res.samples] + [f"val_{n}" for n in res.values])


def _signature(name: str, head: list, cfg: TermConfig, jacobian: bool) -> str:
    args = head + [("i", "int"), ("pi", "int"), ("e", "int")] + _args(cfg, jacobian)
    return f"{name}({', '.join(f'{a}: {t}' for a, t in args)})"


def _evaluate_body(w: Writer, cfg: TermConfig) -> None:
    with w.definition("@wp.func", _signature(f"evaluate_body_{cfg.tag}", _EVALUATE_HEAD, cfg, False),
                      f"Term {cfg.residual.name!r}: the weighted rows of item e of instance i (values at row pi)."):
        values = _item(w, cfg, detach=True)
        w(f"r = _eval_{cfg.tag}({values}) * w", "o = row[e]")
        for a in range(cfg.residual.rows):
            w(f"out[i, o + {a}] = r[{a}]")


def _jacobian_body(w: Writer, cfg: TermConfig) -> None:
    res, widths = cfg.residual, cfg.width
    with w.definition("@wp.func", _signature(f"jacobian_body_{cfg.tag}", _JACOBIAN_HEAD, cfg, True),
                      f"Term {res.name!r}: the rows of item e of instance i, per dof column."):
        values = _item(w, cfg, detach=False)
        jacobian_lines(w, cfg, values)
        w("o = row[e]")
        col = 0
        for n in res.samples:
            if cfg.kind[n] == "dof":
                w(f"c_{n} = column_{n}[e]")
                for a in range(res.rows):
                    w(f"jac[i, o + {a}, c_{n}] += J[{a}, {col}]")
            else:
                w(f"b_{n} = column_{n}[e]")
                with w.block("for d in range(affects.shape[1]):"):
                    with w.block(f"if affects[b_{n}, d] != 0:"):
                        w("Sd = S[i, d]")
                        for a in range(res.rows):
                            w(f"jac[i, o + {a}, d] += " + " + ".join(f"J[{a}, {col + c}] * Sd[{c}]" for c in range(6)))
            col += widths[n]


def _kernel(w: Writer, name: str, configs: list[TermConfig], jacobian: bool) -> None:
    head = _JACOBIAN_HEAD if jacobian else _EVALUATE_HEAD
    params = [f"{a}: {t}" for a, t in head] + ["problem: wp.array(dtype=wp.int32)"]
    for k, cfg in enumerate(configs):
        params += [f"t{k}_{a}: {t}" for a, t in _args(cfg, jacobian)]
    body = "jacobian_body" if jacobian else "evaluate_body"
    with w.definition('@wp.kernel(module="unique")', f"{name}({', '.join(params)})"):
        w("s, i = wp.tid()", "pi = problem[i]")
        start = None
        for k, cfg in enumerate(configs):
            own = ", ".join(f"t{k}_{a}" for a, _ in _args(cfg, jacobian))
            with w.block(f"{'elif' if k else 'if'} s < t{k}_end:"):
                e = "s" if start is None else f"s - {start}"
                w(f"{body}_{cfg.tag}({', '.join(a for a, _ in head)}, i, pi, {e}, {own})")
            start = f"t{k}_end"


def module(configs: list[TermConfig]):
    """Generate, write and import the evaluation module of ``configs`` (``evaluate_fused``,
    ``jacobian_fused``); returns its ``GeneratedFile``.

    Raises:
        NotImplementedError: For a term with a sample that is not a twist or a dof (naming the term).
    """
    if not configs:
        raise ValueError("evaluate: an evaluation module needs at least one residual term")
    for cfg in configs:
        bad = [f"{n}: {k}" for n, k in cfg.kinds if k not in SAMPLE_KINDS]
        if bad:
            raise NotImplementedError(f"evaluate: residual {cfg.residual.name!r} has samples {', '.join(bad)}; the dense "
                                      f"residual vector is evaluated for twist (br.Body) and dof (br.Dof) samples only")
    w = Writer()
    notes = head(w, configs)
    w("from newton_branch.problem.samples import detached_pose, detached_scalar, twist_delta")
    for cfg in dict((c.tag, c) for c in configs).values():
        eval_functions(w, cfg)
        _evaluate_body(w, cfg)
        _jacobian_body(w, cfg)
    _kernel(w, "evaluate_fused", list(configs), jacobian=False)
    _kernel(w, "jacobian_fused", list(configs), jacobian=True)
    what = ", ".join(f"{c.residual.name} ({', '.join(f'{n}: {k}' for n, k in c.kinds)})" for c in configs)
    prov = Provenance(__name__, "evaluate", "vector", 0, notes=(f"terms: {what}", *notes))
    return write_module(prov, w.text())


__all__ = ["module", "SAMPLE_KINDS"]
