"""``BranchObjective``: an IK objective stated as a ``@br.residual``, the one path by which objectives reach
both optimizers (user-defined ones, posture, collision, and Newton's own, translated in ``objectives``).

``BranchObjective(residual, weight=, **bindings)`` (or a subclass with ``residual`` as a class attribute):

* a ``br.Body`` parameter: links (Newton body index or name, ``Links(...)``, or a sequence); ``br.Dof``: dofs of
  one-coordinate joints (index, one-dof joint name, ``Dofs(...)``, or a sequence). Each position is an *item*;
  every sample parameter names the same number ``E`` of items.
* a value parameter: shared (the type's shape), per item ``(E, ...)`` or per problem ``(n_problems, E, ...)``; a
  ``wp.array`` (float32 words, contiguous) is read by reference at every solve, anything else copied once.
* ``weight``: a scalar or one per item, finite and >= 0. Item ``e`` owns ``R`` rows from ``rows[e]`` (default
  ``e * R``) of ``dim`` (default ``E * R``); rows no item owns stay zero.

Both optimizers evaluate it from the same generated code (``codegen.evaluate``): its rows are the residual's own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.codegen import evaluate, linearize
from newton_branch.problem.samples import SAMPLE_TYPES
from newton_branch.problem.terms import Residual, type_name, value_type_shape

from ._newton import IKObjective
from .model import SCALAR_JOINTS, dof_coordinates

SAMPLE_KINDS = {t: kind for t, kind in SAMPLE_TYPES.items() if kind in evaluate.SAMPLE_KINDS}
"""Sample type -> kind, for the samples an IK objective takes (``br.Body``: twist, ``br.Dof``: dof)."""


class Links(tuple):
    """Links (Newton body indices or names) bound to a ``br.Body`` parameter, one item each."""

    def __new__(cls, *links):
        return super().__new__(cls, _flat(links))


class Dofs(tuple):
    """Dofs (Newton dof indices or one-dof joint names) bound to a ``br.Dof`` parameter, one item each."""

    def __new__(cls, *dofs):
        return super().__new__(cls, _flat(dofs))


def _flat(keys) -> tuple:
    if len(keys) == 1 and isinstance(keys[0], (list, tuple, np.ndarray, range)):
        keys = keys[0]
    return tuple(k.item() if isinstance(k, np.generic) else k for k in keys)


def _selector(value) -> tuple:
    """A sample binding as a tuple of keys (one per item)."""
    if isinstance(value, (Links, Dofs)):
        return tuple(value)
    if isinstance(value, (str, int, np.integer)) and not isinstance(value, bool):
        return (value.item() if isinstance(value, np.generic) else value,)
    if isinstance(value, (list, tuple, range, np.ndarray)):
        return _flat((value,))
    raise TypeError(f"cannot read {type(value).__name__} as links or dofs")


@dataclass
class Value:
    """One value parameter of a bound objective: a copied constant ``const`` of shape ``(P|1, E|1, *shape)``
    or a ``wp.array`` read by reference through ``ref``, a 2-D view ``(P|1, E|1)`` of the annotated type."""

    annotation: object
    const: np.ndarray | None = None
    ref: wp.array | None = None
    source: object = None  # the user's array, kept alive while ``ref`` views it

    @property
    def words(self) -> int:
        shape, _ = value_type_shape(self.annotation)
        return math.prod(shape)

    def device_view(self, device) -> wp.array:
        """The value as a 2-D ``wp.array`` ``(P|1, E|1)`` of its type on ``device``."""
        if self.ref is not None:
            return self.ref
        return wp.array(self.const, dtype=warp_dtype(self.annotation), device=device)

    def words_view(self) -> wp.array:
        """``ref`` as float32 words ``(P|1, (E|1) * words)``."""
        rows, cols = self.ref.shape
        return wp.array(ptr=self.ref.ptr, dtype=wp.float32, shape=(rows, cols * self.words), device=self.ref.device, copy=False)


def warp_dtype(annotation):
    """The ``wp.array`` dtype of a value annotation (``float`` -> ``wp.float32``)."""
    return wp.float32 if annotation is float else wp.int32 if annotation is int else annotation


@dataclass
class Items:
    """A ``BranchObjective`` bound to a model.

    Attributes:
        label: How errors name the objective.
        residual: Its ``br.Residual``; E: item count.
        samples: Sample parameter -> ``(kind, indices)``: ``"twist"`` and Newton body indices, or ``"dof"``
            and Newton dof indices, ``(E,)`` int32.
        values: Value parameter -> ``Value``.
        weight: ``(E,)`` float32. rows: first row of each item in the objective's block, ``(E,)`` int32.
        dim: The objective's residual rows.
    """

    label: str
    residual: Residual
    E: int
    samples: dict
    values: dict
    weight: np.ndarray
    rows: np.ndarray
    dim: int

    def config(self) -> linearize.TermConfig:
        kinds = {n: k for n, (k, _) in self.samples.items()}
        return linearize.TermConfig.of(self.residual, kinds, {n: 6 if k == "twist" else 1 for n, k in kinds.items()})


class BranchObjective(IKObjective):
    """An IK objective stated as a ``@br.residual`` (see the module docstring for the bindings).

    Args:
        residual: The ``br.Residual`` (default: the class attribute ``residual``).
        weight: Scalar or per-item weights.
        rows, dim: Item rows and the objective's row count (defaults ``e * R`` and ``E * R``).
        **bindings: One per residual parameter.

    Raises:
        TypeError: Naming the objective and parameter: a missing or unknown binding, a sample parameter
            bound to values or to samples of the other kind, a value parameter bound to links or dofs,
            a residual over a ``br.Tangent`` (IK objectives sample twists and dofs).
        ValueError: For items of unequal counts, rows outside ``dim``, a bad weight.
    """

    residual: Residual | None = None
    any_joint_dofs = False  # br.Dof samples of multi-coordinate joints (Newton's joint-limit objective reads those)

    def __init__(self, residual: Residual | None = None, *, weight=1.0, rows=None, dim: int | None = None, **bindings):
        super().__init__()
        self.residual = residual if residual is not None else type(self).residual
        label = self.label()
        if not isinstance(self.residual, Residual):
            raise TypeError(f"{label}: residual must be a @br.residual function, got {type(self.residual).__name__}")
        res = self.residual
        res.check_bindings(label, bindings)
        counts = {}
        for n in res.samples:
            t, v = res.annotation(n), bindings[n]
            if t not in SAMPLE_KINDS:
                raise TypeError(f"{label}: parameter {n!r} is annotated {type_name(t)}; IK objectives sample links (br.Body) and dofs (br.Dof)")
            want, other = (Links, Dofs) if t is br.Body else (Dofs, Links)
            if isinstance(v, other):
                raise TypeError(f"{label}: parameter {n!r} is annotated {type_name(t)} but is bound to {type(v).__name__}{tuple(v)!r}; "
                                f"bind it to {'links (body indices or names)' if t is br.Body else 'dofs (dof indices or one-dof joint names)'}")
            try:
                counts[n] = len(_selector(v))
            except TypeError as exc:
                raise TypeError(f"{label}: parameter {n!r} ({type_name(t)}): {exc}") from None
            if counts[n] == 0 and dim is None:
                raise ValueError(f"{label}: parameter {n!r} selects no {'links' if t is br.Body else 'dofs'}")
        if len(set(counts.values())) > 1:
            raise ValueError(f"{label}: sample parameters select different item counts {counts}; each item takes one of each")
        for n in res.values:
            if isinstance(bindings[n], (Links, Dofs)):
                raise TypeError(f"{label}: parameter {n!r} is a value ({type_name(res.annotation(n))}) but is bound to {type(bindings[n]).__name__}")
        self.E = next(iter(counts.values()), 0)
        self.rows = np.arange(self.E, dtype=np.int32) * res.rows if rows is None else np.asarray(rows, np.int32).reshape(-1)
        self.dim = self.E * res.rows if dim is None else int(dim)
        if self.rows.shape != (self.E,) or np.any(self.rows < 0) or np.any(self.rows + res.rows > self.dim):
            raise ValueError(f"{label}: rows must give each of the {self.E} items {res.rows} row(s) within dim = {self.dim}")
        self.weight = weight
        self._weight_values()
        self.bindings = dict(bindings)
        self._items = None
        self._launch = None

    # -- description ---------------------------------------------------------------------------------
    def label(self) -> str:
        res = getattr(self, "residual", None)
        return f"{type(self).__name__}({res.name})" if isinstance(res, Residual) else type(self).__name__

    def _weight_values(self) -> np.ndarray:
        w = np.asarray(self.weight, np.float64)
        if w.ndim == 0:
            w = np.full(self.E, float(w))
        if w.shape != (self.E,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"{self.label()}: weight must be a finite number >= 0 or {self.E} such numbers (one per item)")
        return w.astype(np.float32)

    # -- binding -------------------------------------------------------------------------------------
    def bind(self, model) -> Items:
        """Resolve links, dofs and values against ``model``; every error names the objective and item.

        Raises:
            ValueError: A link or dof the robot does not have (with the close names), a dof of a
                multi-coordinate joint, a value of the wrong shape or dtype.
        """
        full = br.Articulation.from_newton(model)
        label, res = self.label(), self.residual
        samples = {}
        for n in res.samples:
            kind = SAMPLE_KINDS[res.annotation(n)]
            keys = _selector(self.bindings[n])
            samples[n] = (kind, np.array([_resolve(full, model, label, n, kind, k, self.any_joint_dofs) for k in keys], np.int32))
        values = {n: _bind_value(label, n, res.annotation(n), self.bindings[n], self.E) for n in res.values}
        return Items(label, res, self.E, samples, values, self._weight_values(), self.rows, self.dim)

    # -- Newton's IKObjective API --------------------------------------------------------------------
    def residual_dim(self) -> int:
        return self.dim

    def supports_analytic(self) -> bool:
        return True

    def init_buffers(self, model, jacobian_mode) -> None:
        self._require_batch_layout()
        self._items = self.bind(model)
        self._launch = None
        self._model = model
        self._seed = wp.zeros((self.n_batch, self.total_residuals), dtype=wp.float32, device=self.device)
        del jacobian_mode  # both Jacobian paths read the same launch

    def _launches(self, start_idx: int) -> ResidualLaunch:
        if self._launch is None or self._launch.start != start_idx:
            self._launch = ResidualLaunch(self._model, [Term.whole(self._items, start_idx)], self.device, start=start_idx)
        return self._launch

    def compute_residuals(self, body_q, joint_q, model, residuals, start_idx, problem_idx) -> None:
        self._problem_idx = problem_idx  # Newton's analytic Jacobian call passes none: values are read at these rows
        if self.E:
            self._launches(start_idx).evaluate(body_q, joint_q, residuals, problem_idx)

    def compute_jacobian_analytic(self, body_q, joint_q, model, jacobian, joint_S_s, start_idx) -> None:
        if self.E:
            self._launches(start_idx).jacobian(body_q, joint_q, jacobian, joint_S_s, self._problem_rows())

    def compute_jacobian_autodiff(self, tape, model, jacobian, start_idx, dq_dof) -> None:
        """One backward pass per row (a row may depend on every dof), as Newton's objectives do."""
        self._require_batch_layout()
        if not self.E:
            return
        seed = self._seed.flatten()
        for r in range(self.dim):
            self._seed.zero_()
            wp.launch(_seed_column, dim=self.n_batch, inputs=[start_idx + r], outputs=[self._seed], device=self.device)
            tape.backward(grads={tape.outputs[0]: seed})
            wp.launch(_fill_row, dim=(self.n_batch, dq_dof.shape[1]), inputs=[tape.gradients[dq_dof], start_idx + r],
                      outputs=[jacobian], device=self.device)
            tape.zero()

    def _problem_rows(self):
        if getattr(self, "_problem_idx", None) is not None:
            return self._problem_idx
        rows = getattr(self, "_identity_rows", None)
        if rows is None or rows.shape[0] != self.n_batch:
            rows = self._identity_rows = wp.array(np.arange(self.n_batch, dtype=np.int32), device=self.device)
        return rows


def body_index(full, key, where: str) -> int:
    """Body index of the link ``key`` (index or name) of articulation ``full``; a ``ValueError`` prefixed by
    ``where`` names the link (and close names)."""
    try:
        return full.body_index(key.item() if isinstance(key, np.generic) else key)
    except (ValueError, IndexError, TypeError) as exc:
        raise ValueError(f"{where}: link {key!r}: {exc}") from None


def _resolve(full, model, label: str, param: str, kind: str, key, any_joint: bool = False) -> int:
    where = f"{label}: parameter {param!r}"
    if kind == "twist":
        return body_index(full, key, where)
    n_dofs = sum(full.dof_width)
    if isinstance(key, str):
        bodies = [b for b in range(full.n_bodies) if key in (full.joint_names[b], full.joint_names[b].rsplit("/", 1)[-1])]
        if len(bodies) != 1 or full.dof_width[bodies[0]] != 1:
            raise ValueError(f"{where}: dof {key!r} is not the name of a one-dof joint of this robot; give a dof index 0..{n_dofs - 1}")
        return full.dof_start[bodies[0]]
    if isinstance(key, bool) or not isinstance(key, (int, np.integer)) or not 0 <= int(key) < n_dofs:
        raise ValueError(f"{where}: dof {key!r} is not a dof of this robot (dofs 0..{n_dofs - 1})")
    d = int(key)
    b = next(b for b in range(full.n_bodies) if full.dof_start[b] <= d < full.dof_start[b] + full.dof_width[b])
    if full.joint_types[b] not in SCALAR_JOINTS and not any_joint:
        raise ValueError(f"{where}: dof {d} belongs to the {full.joint_types[b]} joint {full.joint_names[b]!r}; br.Dof samples one-coordinate "
                         f"joints ({', '.join(SCALAR_JOINTS)}) only")
    return d


def _bind_value(label: str, name: str, annotation, value, E: int) -> Value:
    """A value binding as a ``Value`` (see the module docstring for the shapes)."""
    shape, kind = value_type_shape(annotation)
    where = f"{label}: parameter {name!r} ({type_name(annotation)})"
    allowed = " or ".join(str(s + shape) for s in ((), (E,), ("n_problems", E)))

    def lead_of(full):
        """The 2-D view ``(P|1, E|1)`` of a value whose whole shape is ``full``, or ``None``."""
        n = len(shape)
        if n and full[len(full) - n:] != shape:
            return None
        lead = full[: len(full) - n] if n else full
        if lead == ():
            return (1, 1)
        if lead == (E,):
            return (1, E)
        if len(lead) == 1 and E == 1:
            return (lead[0], 1)
        if len(lead) == 2 and lead[1] == E:
            return lead
        return None

    if isinstance(value, wp.array):
        dt = value.dtype
        dt_shape = tuple(getattr(dt, "_shape_", ()))
        scalar = getattr(dt, "_wp_scalar_type_", dt)
        want = wp.float32 if kind == "f" else wp.int32
        if scalar is not want:
            raise TypeError(f"{where}: a wp.array of dtype {type_name(dt)}; it must hold {want.__name__} words")
        if kind != "f":
            raise TypeError(f"{where}: integer values are bound as constants (numpy or Python), not by reference")
        full = tuple(value.shape) + dt_shape
        lead = lead_of(full)
        if lead is None:
            raise ValueError(f"{where}: a wp.array of shape {tuple(value.shape)} and dtype {type_name(dt)} ({full} words) does not fit; allowed: {allowed}")
        if not value.is_contiguous:
            raise ValueError(f"{where}: the wp.array must be contiguous (it is read by reference)")
        ref = wp.array(ptr=value.ptr, dtype=warp_dtype(annotation), shape=lead, device=value.device, copy=False)
        return Value(annotation, ref=ref, source=value)
    if getattr(value, "_shape_", None) is not None:
        value = tuple(value)
    arr = np.asarray(value)
    if arr.dtype == object or (kind == "f" and arr.dtype.kind not in "fiu") or (kind == "i" and arr.dtype.kind not in "iu"):
        raise TypeError(f"{where}: cannot read {type(value).__name__} as {'numbers' if kind == 'f' else 'integers'}")
    full = tuple(arr.shape)
    lead = lead_of(full)
    if lead is None:
        raise ValueError(f"{where}: shape {full} does not fit; allowed: {allowed}")
    if kind == "f" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: values are not finite")
    const = arr.astype(np.float32 if kind == "f" else np.int32).reshape(lead + shape)
    return Value(annotation, const=const)


@wp.kernel
def _seed_column(column: int, seed: wp.array2d(dtype=wp.float32)):
    seed[wp.tid(), column] = 1.0


@wp.kernel
def _fill_row(grad: wp.array2d(dtype=wp.float32), row: int, jacobian: wp.array3d(dtype=wp.float32)):
    i, d = wp.tid()
    jacobian[i, row, d] = grad[i, d]


@dataclass
class Term:
    """Items of one residual evaluated together: ``parts`` lists ``(Items, item indices, first row)``.

    ``solved``: every dof sample of every item is a solved dof (the term enters the solve); other terms
    only contribute to Newton's residual vector (their rows are constant during a solve).
    """

    residual: Residual
    kinds: tuple
    parts: list = field(default_factory=list)
    solved: bool = True

    @staticmethod
    def whole(items: Items, start: int) -> Term:
        cfg = items.config()
        return Term(items.residual, cfg.kinds, [(items, np.arange(items.E, dtype=np.int32), start)])

    @property
    def E(self) -> int:
        return sum(len(ix) for _, ix, _ in self.parts)

    def config(self) -> linearize.TermConfig:
        return self.parts[0][0].config()

    def elements(self, name: str) -> np.ndarray:
        return np.concatenate([items.samples[name][1][ix] for items, ix, _ in self.parts]).astype(np.int32)

    def rows(self) -> np.ndarray:
        """Absolute rows of the items in Newton's residual vector."""
        return np.concatenate([start + items.rows[ix] for items, ix, start in self.parts]).astype(np.int32)

    def weights(self) -> np.ndarray:
        return np.concatenate([items.weight[ix] for items, ix, _ in self.parts]).astype(np.float32)

    def constant(self, name: str) -> np.ndarray | None:
        """The value ``(E, *shape)`` if every part's is a constant shared by all problems, else ``None``."""
        out = []
        for items, ix, _ in self.parts:
            v = items.values[name]
            if v.const is None or v.const.shape[0] != 1:
                return None
            out.append(v.const[0][np.minimum(ix, v.const.shape[1] - 1)])
        return np.concatenate(out)


def group_terms(bound: list[tuple[Items, int]], solved_dof) -> list[Term]:
    """Items of the objectives ``bound`` (``(Items, first row)``) as terms, in order: items of one residual
    on pairwise distinct samples share a term (a sample slice names each block once); an item whose dof
    samples are not all solved (``solved_dof[d]`` false) goes to a term that is only evaluated."""
    terms: list[Term] = []
    for items, start in bound:
        cfg = items.config()
        for e in range(items.E):
            solved = all(bool(solved_dof[ix[e]]) for k, ix in items.samples.values() if k == "dof")
            key = (linearize.residual_key(items.residual), cfg.kinds, solved)
            for t in terms:
                if (linearize.residual_key(t.residual), t.kinds, t.solved) == key and all(
                        int(items.samples[n][1][e]) not in set(t.elements(n).tolist()) for n in items.residual.samples):
                    break
            else:
                t = Term(items.residual, cfg.kinds, [], solved)
                terms.append(t)
            if t.parts and t.parts[-1][0] is items:
                last = t.parts[-1]
                t.parts[-1] = (items, np.append(last[1], e).astype(np.int32), start)
            else:
                t.parts.append((items, np.array([e], np.int32), start))
    return terms


def affects_table(model) -> np.ndarray:
    """``(body_count, joint_dof_count)`` int32: 1 where dof ``d`` moves body ``b`` (a joint on its path to the root)."""
    full = br.Articulation.from_newton(model)
    out = np.zeros((full.n_bodies, sum(full.dof_width)), np.int32)
    for b in range(full.n_bodies):
        a = b
        while a >= 0:
            out[b, full.dof_start[a] : full.dof_start[a] + full.dof_width[a]] = 1
            a = full.parent[a]
    return out


class ResidualLaunch:
    """The generated evaluation of ``terms`` on a model's state arrays (``codegen.evaluate``): Newton's
    residual rows (``evaluate``) and their Jacobian rows (``jacobian``), one launch each.

    Values are read at row ``problem[i]`` of their arrays; ``values`` overrides a term's value arrays
    (``{(term index, name): wp.array (B|1, E|1)}``, the per-row buffers of ``IKOptimizerBranch``).
    """

    def __init__(self, model, terms: list[Term], device, start: int = 0, values: dict | None = None):
        self.start, self.device = start, device
        self.file = evaluate.module([t.config() for t in terms])
        self.n_items = sum(t.E for t in terms)
        coord = dof_coordinates(model)
        self._affects = wp.array(affects_table(model), dtype=wp.int32, device=device)
        self._terms = []  # per term: ([end, rows, weights], per sample (kind, index, column), [values])
        end = 0
        for k, t in enumerate(terms):
            end += t.E
            head = [end, wp.array(t.rows(), dtype=wp.int32, device=device),
                    wp.array(t.weights().reshape(1, -1), dtype=wp.float32, device=device)]
            samples = []
            for n in t.residual.samples:
                kind = dict(t.kinds)[n]
                el = t.elements(n)
                index = el if kind == "twist" else coord[el]
                samples.append((kind, wp.array(index.astype(np.int32), dtype=wp.int32, device=device),
                                wp.array(el, dtype=wp.int32, device=device)))
            vals = []
            for n in t.residual.values:
                if values and (k, n) in values:
                    vals.append(values[(k, n)])
                elif len(t.parts) == 1:
                    vals.append(t.parts[0][0].values[n].device_view(device))
                else:
                    const = t.constant(n)
                    if const is None:
                        raise ValueError(f"evaluation of {t.residual.name!r}: items of several objectives need per-row value buffers")
                    vals.append(wp.array(const[None], dtype=warp_dtype(t.residual.annotation(n)), device=device))
            self._terms.append((head, samples, vals))

    def _inputs(self, body_q, joint_q, jacobian: bool) -> list:
        out = []
        for head, samples, vals in self._terms:
            out += head
            for kind, index, column in samples:
                out += [body_q if kind == "twist" else joint_q, index] + ([column] if jacobian else [])
            out += vals
        return out

    def evaluate(self, body_q, joint_q, residuals, problem) -> None:
        """``residuals[i, row]`` of every item's rows at ``body_q`` ``(B, body_count)``, ``joint_q`` ``(B, joint_coord_count)``."""
        wp.launch(self.file.module.evaluate_fused, dim=(self.n_items, body_q.shape[0]), device=self.device,
                  inputs=[residuals, problem] + self._inputs(body_q, joint_q, False))

    def jacobian(self, body_q, joint_q, jacobian, S, problem) -> None:
        """Adds every item's rows to ``jacobian`` ``(B, rows, joint_dof_count)``; ``S`` world-frame motion subspaces ``(B, joint_dof_count)``."""
        wp.launch(self.file.module.jacobian_fused, dim=(self.n_items, body_q.shape[0]), device=self.device,
                  inputs=[jacobian, S, self._affects, problem] + self._inputs(body_q, joint_q, True))


__all__ = ["BranchObjective", "Links", "Dofs", "Items", "Term", "Value", "group_terms", "ResidualLaunch", "affects_table"]
