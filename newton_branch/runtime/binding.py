"""Binding a problem's data to the device: the arrays a compiled solver reads, by reference.

A ``Plan`` is symbolic; ``br.compile`` is given the bound problem (``problem=``, default the one the
plan was made from) and binds, once:

* the twists' motion subspaces ``S`` and frame changes ``X`` (``(B, T, n)`` views of the caller's arrays);
* every residual term: its samples' state arrays, values and weight as 3-D views, and the fused
  linearize kernel over all of them (``codegen.linearize``), one launch per ``linearize()``;
* every damping, quadratic and coupling term: a gather of its coefficients into the workspace at each ``factor()``
  (``codegen.coefficients``).

After this nothing is allocated: a solver only launches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp

from ..codegen import coefficients, linearize
from ..plan import symbolic
from ..plan.symbolic import block_term_sources
from ..problem.blocksets import BlockSlice, TwistSet
from ..problem.problem import full_shape, matrix_layouts, value_layouts
from ..problem.terms import Coupling, Damping, PerInstance, Quadratic, Residual, value_type_shape
from .storage import ints, same_layout, scalar_count


@dataclass
class Launch:
    """One kernel launch: the kernel, its dim and inputs."""

    kernel: object
    dim: tuple
    inputs: list

    def __call__(self, device) -> None:
        wp.launch(self.kernel, dim=self.dim, inputs=self.inputs, device=device)


def bound_problem(plan, problem):
    """The problem a solver of ``plan`` binds: ``problem``, which must have the plan's structure, or the
    one the plan was made from.

    Raises:
        ValueError: Without a problem (the plan's is gone) or for one of another structure.
    """
    if problem is None:
        problem = plan.problem
        if problem is None:
            raise ValueError("br.compile: this plan's problem is no longer alive (plans hold it weakly); pass the bound "
                             "problem with br.compile(plan, schedule, problem=prob)")
        return problem
    if not hasattr(problem, "terms") or not hasattr(problem, "add"):
        raise TypeError(f"br.compile: problem must be the br.Problem the plan was made from (or one of the same structure), "
                        f"got {type(problem).__name__}")
    if symbolic.of(problem).structure_hash() != plan.symbolic.structure_hash():
        raise ValueError("br.compile: problem= has another structure than the plan (blocks, terms, slots or recipes "
                         "differ); plan it with br.plan(problem, order) or pass the problem the plan was made from")
    return problem


def live_sets(problem) -> dict:
    """Block-set key -> the problem's block set (with its arrays), for every set its terms bind."""
    sets = {}
    for bound in problem.terms:
        for value in bound.bindings.values():
            if isinstance(value, BlockSlice):
                sets[value.base.key] = value.base
                if isinstance(value.base, TwistSet):
                    sets[value.base.tangents.key] = value.base.tangents
    return sets


class Binding:
    """The problem's arrays as the solver's kernels read them (see the module docstring).

    Attributes:
        tangents, twists: The problem's tangent and twist sets (``None`` if absent).
        S, X: ``(B, T, n_dofs)`` motion subspaces and ``(B, T, n_bodies)`` frame changes (placeholders
            of shape ``(1, 1, 1)`` where absent).
        residual_terms: Per residual term its dim and inputs (``kernel`` unset: ``linearize_fused`` runs
            them all; ``linearize.module(configs, ..., term_kernels=True)`` has a kernel per term).
        configs: Per residual term its ``linearize.TermConfig``.
        linearize_launch: The fused launch over every residual term (``None`` without residuals).
        coefficient_launches: Gathers of the damping, quadratic and coupling coefficients.
        file: The linearize module's ``GeneratedFile`` (``None`` without residuals).
    """

    def __init__(self, problem, sym, plan, workspace, work, device, provenance):
        self.problem, self.sym, self.plan = problem, sym, plan
        self.workspace, self.work, self.device = workspace, work, device
        self.B = sym.instances
        sets = live_sets(problem)
        self.twists = next((s for s in sets.values() if s.kind == "twist"), None)
        self.tangents = next((s for s in sets.values() if s.kind == "tangent"), None)
        self.S, self.X = self._factor_arrays()
        self.residual_terms, self.coefficient_launches = [], []
        self.configs = configs = []
        for (start, end), bound in zip(sym.term_sources, problem.terms):
            if end == start:
                continue
            if isinstance(bound.term, Residual):
                configs.append(self._bind_residual(bound, start))
            elif isinstance(bound.term, Damping):
                self._bind_damping(bound, start, end)
            elif isinstance(bound.term, Quadratic):
                self._bind_quadratic(bound, start, end)
            elif isinstance(bound.term, Coupling):
                self._bind_coupling(bound, start, end)
        self.file, self.linearize_launch = None, None
        if configs:
            self.file = linearize.module(configs, provenance)
            inputs = linearize.fused_inputs(work, [(t.inputs, t.dim[0]) for t in self.residual_terms])
            n = sum(t.dim[0] for t in self.residual_terms)
            self.linearize_launch = Launch(self.file.module.linearize_fused, (n, self.B), inputs)

    def linearize(self) -> None:
        if self.linearize_launch is not None:
            self.linearize_launch(self.device)

    def gather_coefficients(self) -> None:
        for launch in self.coefficient_launches:
            launch(self.device)

    def kernels(self) -> list:
        """The kernels launched by ``linearize`` and ``gather_coefficients``."""
        launches = ([self.linearize_launch] if self.linearize_launch else []) + self.coefficient_launches
        return [launch.kernel for launch in launches]

    # -- arrays --------------------------------------------------------------------------------
    def frames3(self, array, n: int, dtype, what: str):
        """View a per-instance array ``(B, [T,] n)`` as ``(B, T, n)``."""
        T = (self.twists or self.tangents).n_frames
        if array is None:
            raise ValueError(f"br.compile: {what} is needed by the solver; pass it to br.tangents/br.twists")
        if not (hasattr(array, "ptr") and hasattr(array, "device")):
            array = wp.array(np.ascontiguousarray(array, dtype=np.float32), dtype=dtype, device=self.device)
        if array.dtype != dtype:
            raise TypeError(f"br.compile: {what} must be a wp.array of {wp.types.type_repr(dtype)}, got {wp.types.type_repr(array.dtype)}")
        if str(array.device) != str(self.device):
            raise ValueError(f"br.compile: {what} is on {array.device}, the solver on {self.device}")
        if array.size != self.B * T * n:
            raise ValueError(f"br.compile: {what} has shape {array.shape}; expected {(self.B,) + ((T,) if T > 1 else ()) + (n,)}")
        return array.reshape((self.B, T, n))

    def _factor_arrays(self):
        x = self.twists
        empty_x = wp.zeros((1, 1, 1), dtype=wp.spatial_matrix, device=self.device)
        if x is None:
            return wp.zeros((1, 1, 1), dtype=wp.spatial_vector, device=self.device), empty_x
        S = self.frames3(x.S, x.robot.n_dofs, wp.spatial_vector, f"the motion subspaces S of {x.name!r}")
        if x.X is None:
            return S, empty_x
        return S, self.frames3(x.X, x.robot.n_bodies, wp.spatial_matrix, f"the frame changes X of {x.name!r}")

    def values3(self, value, annotation, ref, what: str):
        """A value argument or weight as a 3-D array ``(B|1, Ts|1, E|1)`` of its type."""
        dtype = wp.float32 if annotation in (float, wp.float32) else (wp.int32 if annotation is int else annotation)
        shape, _ = value_type_shape(annotation)
        if isinstance(value, PerInstance):
            value = value.values
            lead_map = {(self.B,): (self.B, 1, 1)}
        else:
            lead_map = value_layouts(ref, ref.has_frame_axis)
        if hasattr(value, "ptr") and hasattr(value, "device"):
            value = same_layout(value, dtype)
            lead = tuple(value.shape) if value.dtype == dtype else tuple(value.shape[: value.ndim - len(shape)])
            if lead not in lead_map:
                raise ValueError(f"{what}: shape {tuple(value.shape)} does not fit")
            if value.dtype != dtype:
                raise TypeError(f"{what}: bind a wp.array of {wp.types.type_repr(dtype)} by reference (got {wp.types.type_repr(value.dtype)})")
            if str(value.device) != str(self.device):
                raise ValueError(f"{what}: array is on {value.device}, the solver on {self.device}; move it with .to()")
            return value.reshape(lead_map[lead])
        arr = np.asarray(value, dtype=np.float32 if dtype is not wp.int32 else np.int32)
        lead = arr.shape[: arr.ndim - len(shape)]
        if lead not in lead_map:
            raise ValueError(f"{what}: shape {arr.shape} does not fit")
        arr = np.ascontiguousarray(arr.reshape(lead_map[lead] + tuple(shape)))
        return wp.array(arr, dtype=dtype, device=self.device)

    # -- terms ---------------------------------------------------------------------------------
    def _bind_residual(self, bound, start: int) -> linearize.TermConfig:
        term: Residual = bound.term
        ref = bound.bindings[term.samples[0]]
        E, Ts = len(ref.elements), len(ref.frames)
        kinds = {n: bound.bindings[n].kind for n in term.samples}
        widths = {n: (1 if kinds[n] == "dof" else bound.bindings[n].owner.element_width(bound.bindings[n].elements[0]))
                  for n in term.samples}
        slot0 = self.workspace.slots + self.plan.layout.slot_offset[start]
        inputs = [self.work, slot0, E, self.values3(bound.weight, wp.float32, ref, f"term {bound.name!r}: weight")]
        for n in term.samples:
            sl = bound.bindings[n]
            if sl.kind == "twist":
                inputs.append(self.frames3(sl.base.pose, sl.base.robot.n_bodies, wp.transform, f"the poses of {sl.base.name!r}"))
            elif sl.kind == "dof":
                inputs.append(self.frames3(sl.base.q, sl.base.robot.n_dofs, wp.float32, f"the joint coordinates q of {sl.base.name!r}"))
            if sl.kind in ("twist", "dof"):
                inputs += [ints(sl.elements, self.device), ints(sl.frames, self.device)]
        for n in term.values:
            inputs.append(self.values3(bound.bindings[n], term.annotation(n), ref, f"term {bound.name!r}: argument {n!r}"))
        self.residual_terms.append(Launch(None, (E * Ts, self.B), inputs))  # instances vary fastest
        return linearize.TermConfig.of(term, kinds, widths)

    def _bind_damping(self, bound, start: int, end: int):
        sl = bound.term.blocks
        weight = bound.term.weight
        B, Ts = self.B, len(sl.frames)
        per_src, n_per_frame = block_term_sources(sl)
        mode, n_values = 0, 1  # mode 0: one weight; 1: per coordinate; 2: per block
        if isinstance(weight, PerInstance):
            rows = coefficients.as_instance_rows(weight.values, B, 1, self.device, f"term {bound.name!r}: weight")
        elif isinstance(weight, (int, float, np.number)):
            rows = coefficients.as_instance_rows(np.float32(weight), B, 1, self.device, f"term {bound.name!r}: weight")
        else:
            size = scalar_count(weight)
            framed_values = sl.has_frame_axis and size in (Ts * n_per_frame, B * Ts * n_per_frame)
            n_values = Ts * n_per_frame if framed_values else n_per_frame
            rows = coefficients.as_instance_rows(weight, B, n_values, self.device, f"term {bound.name!r}: weight")
            mode = 1 if sl.kind in ("tangent", "dof") else 2
        base = n_per_frame if n_values > n_per_frame else 0
        firsts = [fi * base + coords[0] if mode else 0 for fi, _, coords in per_src]
        slots = [self.workspace.coefficient_offset[s] for s in range(start, end)]
        widths = [self.sym.src_width[s] for s in range(start, end)]
        self.coefficient_launches.append(Launch(coefficients.damping_kernel, (end - start, B), [
            self.work, rows, ints(slots, self.device), ints(widths, self.device), ints(firsts, self.device), mode]))

    def _bind_quadratic(self, bound, start: int, end: int):
        sl = bound.term.blocks
        M = bound.term.M
        B, Ts, E = self.B, len(sl.frames), len(sl.elements)
        w = sl.owner.element_width(sl.elements[0])
        per_instance_blocks = scalar_count(M) // (w * w)
        if per_instance_blocks in (B * Ts * E, Ts * E) and sl.has_frame_axis:
            n_blocks = Ts * E
        elif per_instance_blocks in (B * E, E):
            n_blocks = E
        else:
            n_blocks = 1
        rows = coefficients.as_instance_rows(M, B, n_blocks * w * w, self.device, f"term {bound.name!r}: M")
        firsts = []
        for fi, e, _ in block_term_sources(sl)[0]:
            b = (fi * E + e) if n_blocks == Ts * E else (e if n_blocks == E else 0)
            firsts.append(b * w * w)
        slots = [self.workspace.coefficient_offset[s] for s in range(start, end)]
        self.coefficient_launches.append(Launch(coefficients.matrix_kernel, (end - start, B), [
            self.work, rows, ints(slots, self.device), ints([w] * (end - start), self.device), ints(firsts, self.device)]))

    def _bind_coupling(self, bound, start: int, end: int):
        a, b, C = bound.term.a, bound.term.b, bound.term.C
        wa, wb = a.owner.element_width(a.elements[0]), b.owner.element_width(b.elements[0])
        framed = a.has_frame_axis or b.has_frame_axis
        lead = matrix_layouts(a, framed)[full_shape(C)[:-2]]  # checked by Problem.add
        _, Tv, Ev = lead  # the per-instance view (B|1, T|1, E|1) of C's pairs
        rows = coefficients.as_instance_rows(C, self.B, Tv * Ev * wa * wb, self.device, f"term {bound.name!r}: C")
        E = len(a.elements)
        firsts = [((k // E if Tv > 1 else 0) * Ev + (k % E if Ev > 1 else 0)) * wa * wb for k in range(end - start)]
        slots = [self.workspace.coefficient_offset[s] for s in range(start, end)]
        self.coefficient_launches.append(Launch(coefficients.coupling_kernel, (end - start, self.B), [
            self.work, rows, ints(slots, self.device), wa, wb, ints(firsts, self.device)]))
