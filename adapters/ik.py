"""Single-frame IK inside Newton's Levenberg-Marquardt optimizer (paper Sec. IV-a, V-A).

``IKOptimizerBranch`` subclasses ``newton.ik.IKOptimizerLM``. It overrides residual evaluation, the
Jacobian step and the linear solve, and inherits everything else: the damping schedule on its
``lambda_values``, step integration, acceptance (``_accept_reject``, ``_update_lm_state``), the
objectives API, ``step(joint_q_in, joint_q_out, iterations=)``, ``reset`` and ``compute_costs``.

* Its problem is stated with the library's public API from the optimizer's own objectives
  (``IKObjectivePosition``, ``IKObjectiveRotation``, ``IKObjectiveJointLimit``, and the posture
  objective ``IKObjectivePosture`` defined here): ``br.Articulation.from_newton``, ``br.tangents``,
  ``br.twists`` on Newton's FK poses and motion subspaces, the ``@br.residual`` terms of
  ``adapters/problems.py`` (Newton's residual definitions and weights, so costs equal native's),
  ``br.damping(u, weight=br.per_instance(self.lambda_values))`` bound by reference, ``br.plan`` and
  ``br.compile``.
* Kinematics (FK poses and motion subspaces) are refreshed before every linearization, so J and r are
  consistent after a rejected step: the paper's one divergence from native, whose analytic mode reuses
  the rejected proposal's poses.
* The predicted reduction is native's ``0.5 dz^T (lambda dz - g)`` with ``g = -(J^T J + lambda I) dz``
  (the normal equations the step solves), i.e. ``lambda |dz|^2 + 0.5 |J dz|^2``; ``J dz`` is the change
  of the (affine) residual definitions at the step's body twists.
* Locked joints are removed from the solve (width 0 in the articulation); the step is scattered into
  Newton's dof vector with exact zeros there.

``MultiStartIK`` subclasses ``newton.ik.IKSolver`` (its seed pulling, per-problem best-cost selection
and gather) for the paper's protocol: 17 starts per problem (the nominal pose and 16 uniform within
the joint limits), 24 LM iterations, best start by cost, with either optimizer (``solver="branch"`` or
``"native"``). ``solve`` builds the objectives from target arrays and runs it; ``ik_metrics`` and
``matched_accuracy`` give the quality metrics and the matched-accuracy gate of DESIGN.md.

Conventions: Newton's. Quaternions ``(x, y, z, w)``; positions [m]; rotations [rad]; ``joint_q`` is
``(rows, joint_coord_count)``, steps and motion subspaces are per dof (``joint_dof_count``).
Everything after construction launches kernels only (no host synchronization, no allocation), so a
whole solve can be captured with ``wp.ScopedCapture``.
"""

from __future__ import annotations

import difflib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import warp as wp
from newton import JointType

# Newton's own motion-subspace functions (what its _compute_motion_subspace_2d kernel calls), so that
# the refresh below is bit-identical to it; private path, pinned with newton 1.8.
from newton._src.sim.articulation import (
    jcalc_motion_subspace,
    write_free_distance_motion_subspace,
)
from newton.ik import (
    IKJacobianType,
    IKObjective,
    IKObjectiveJointLimit,
    IKObjectivePosition,
    IKObjectiveRotation,
    IKOptimizer,
    IKOptimizerLM,
    IKSolver,
)

import newton_branch as br
from newton_branch import schedule as schedule_kinds

from .problems import (
    limit_newton,
    limit_violation,
    orient,
    position_error,
    posture,
    posture_error,
    reach_newton,
)

ORDERS = ("tree", "dense")
SCHEDULES = schedule_kinds.KINDS
SPECIALIZED_SCHEDULES = schedule_kinds.SPECIALIZED_KINDS
_NO_LIMIT_SPAN = 9.9e5  # Newton's IKObjectiveJointLimit treats a wider range as no limit
_SAMPLE_SPAN = 1.0e5  # Newton's IKSolver samples coordinates with a narrower finite range
SCALAR_JOINTS = ("prismatic", "revolute", "d6")  # one coordinate per dof
SUCCESS_POSITION = 1e-3  # [m]: an end-effector within this of its target counts as reached (ik_metrics)
SUCCESS_ROTATION = 1e-2  # [rad]
BRANCH_OPTIONS = ("order", "schedule", "schedule_options", "specialize")  # MultiStartIK(solver="branch", **options)
NATIVE_OPTIONS = ("jacobian_mode",)  # MultiStartIK(solver="native", **options)
_HELPERS = ("_integrate_dq_dof", "_compute_motion_subspace_2d", "_fk_two_pass")  # Newton's specialised kernels

Body = br.Body
position = br.position
rotation_error = br.rotation_error


# -- the posture objective (for both optimizers) ------------------------------------------------


@wp.kernel
def _posture_residuals(
    joint_q: wp.array2d(dtype=wp.float32),
    rest: wp.array(dtype=wp.float32),
    weights: wp.array(dtype=wp.float32),
    dof_coord: wp.array(dtype=wp.int32),
    start: int,
    residuals: wp.array2d(dtype=wp.float32),
):
    i, d = wp.tid()
    w = weights[d]
    if w != 0.0:
        c = dof_coord[d]
        residuals[i, start + d] = w * posture_error(joint_q[i, c], 0.0, rest[c])


@wp.kernel
def _posture_jacobian(weights: wp.array(dtype=wp.float32), start: int, jacobian: wp.array3d(dtype=wp.float32)):
    i, d = wp.tid()
    jacobian[i, start + d, d] = weights[d]


class IKObjectivePosture(IKObjective):
    """Posture (rest-pose) regularizer: one residual row per dof, ``w_d (q_c(d) - rest_c(d))``.

    Args:
        rest_pose: Rest joint coordinates [m or rad], shape ``[joint_coord_count]``; change it between
            solves with ``set_rest_pose`` (both optimizers read it at every solve).
        weights: Per-dof weights, shape ``[joint_dof_count]`` (copied: which dofs carry a weight is part
            of the compiled problem); zero leaves a dof free. Only one-coordinate joints (revolute,
            prismatic, D6 axes) can carry a weight.

    Works with ``IKOptimizerLM`` (analytic and autodiff Jacobians) and ``IKOptimizerBranch``.
    """

    def __init__(self, rest_pose, weights):
        super().__init__()
        self.rest_pose = np.array(_host(rest_pose), dtype=np.float32).reshape(-1)
        self.weights = np.array(_host(weights), dtype=np.float32).reshape(-1)
        if not np.all(np.isfinite(self.rest_pose)):
            raise ValueError(f"IKObjectivePosture: rest_pose has non-finite entries at coordinates {np.flatnonzero(~np.isfinite(self.rest_pose)).tolist()}")
        bad = np.flatnonzero(~np.isfinite(self.weights) | (self.weights < 0))
        if bad.size:
            raise ValueError(f"IKObjectivePosture: posture_weights must be finite and >= 0; dofs {bad.tolist()} are not")
        self.n_dofs = len(self.weights)
        self.e_array = None

    def set_rest_pose(self, rest_pose) -> None:
        """New rest coordinates (``[joint_coord_count]``, finite), used from the next solve on."""
        rest = np.array(_host(rest_pose), dtype=np.float32).reshape(-1)
        if rest.shape != self.rest_pose.shape:
            raise ValueError(f"IKObjectivePosture.set_rest_pose: {rest.size} coordinates; the objective has {self.rest_pose.size}")
        if not np.all(np.isfinite(rest)):
            raise ValueError(f"IKObjectivePosture.set_rest_pose: non-finite entries at coordinates {np.flatnonzero(~np.isfinite(rest)).tolist()}")
        self.rest_pose = rest
        if getattr(self, "_rest", None) is not None:
            self._rest.assign(rest)

    def residual_dim(self) -> int:
        return self.n_dofs

    def supports_analytic(self) -> bool:
        return True

    def validate(self, model) -> None:
        """Raise ``ValueError`` (naming the joint) for wrong sizes or a weight on a multi-coordinate joint."""
        if self.n_dofs != model.joint_dof_count:
            raise ValueError(f"IKObjectivePosture: posture_weights has {self.n_dofs} entries; the model has {model.joint_dof_count} dofs")
        if len(self.rest_pose) != model.joint_coord_count:
            raise ValueError(f"IKObjectivePosture: rest_pose has {len(self.rest_pose)} entries; the model has {model.joint_coord_count} coordinates")
        full = br.Articulation.from_newton(model)
        for b in range(full.n_bodies):
            s, w = full.dof_start[b], full.dof_width[b]
            if w and full.joint_types[b] not in SCALAR_JOINTS and np.any(self.weights[s : s + w] != 0):
                raise ValueError(
                    f"IKObjectivePosture: joint {full.joint_names[b]!r} is a {full.joint_types[b]} joint; posture weights apply to "
                    f"one-coordinate joints (revolute, prismatic, d6) only, set its dofs {list(range(s, s + w))} to 0"
                )

    def init_buffers(self, model, jacobian_mode) -> None:
        self._require_batch_layout()
        self.validate(model)
        self._rest = wp.array(self.rest_pose, dtype=wp.float32, device=self.device)
        self._weights = wp.array(self.weights, dtype=wp.float32, device=self.device)
        self._dof_coord = wp.array(dof_coordinates(model), dtype=wp.int32, device=self.device)
        if jacobian_mode == IKJacobianType.AUTODIFF:
            e = np.zeros((self.n_batch, self.total_residuals), dtype=np.float32)
            e[:, self.residual_offset : self.residual_offset + self.n_dofs] = 1.0
            self.e_array = wp.array(e.flatten(), dtype=wp.float32, device=self.device)

    def compute_residuals(self, body_q, joint_q, model, residuals, start_idx, problem_idx) -> None:
        wp.launch(_posture_residuals, dim=(joint_q.shape[0], self.n_dofs), device=self.device,
                  inputs=[joint_q, self._rest, self._weights, self._dof_coord, start_idx], outputs=[residuals])

    def compute_jacobian_analytic(self, body_q, joint_q, model, jacobian, joint_S_s, start_idx) -> None:
        wp.launch(_posture_jacobian, dim=(joint_q.shape[0], self.n_dofs), device=self.device,
                  inputs=[self._weights, start_idx], outputs=[jacobian])

    def compute_jacobian_autodiff(self, tape, model, jacobian, start_idx, dq_dof) -> None:
        from newton._src.sim.ik.ik_objectives import (
            _limit_jac_fill,  # Newton's diagonal row fill
        )

        self._require_batch_layout()
        tape.backward(grads={tape.outputs[0]: self.e_array})
        wp.launch(_limit_jac_fill, dim=(self.n_batch, self.n_dofs), device=self.device,
                  inputs=[tape.gradients[dq_dof], self.n_dofs, start_idx], outputs=[jacobian])


# -- model helpers and input validation -----------------------------------------------------------


def _host(a):
    return a.numpy() if hasattr(a, "numpy") else np.asarray(a)


def dof_coordinates(model) -> np.ndarray:
    """Joint coordinate read for every dof, as Newton's objectives read it: ``q_start + k`` for the
    ``k``-th dof of a joint (shape ``[joint_dof_count]``, int32)."""
    q_start, qd_start = model.joint_q_start.numpy(), model.joint_qd_start.numpy()
    dof_dim = model.joint_dof_dim.numpy()
    out = np.full(model.joint_dof_count, -1, np.int32)
    for j in range(model.joint_count):
        for k in range(int(dof_dim[j].sum())):
            out[qd_start[j] + k] = q_start[j] + k
    return out


def resolve_locked_joints(model, locked_joints) -> tuple[int, ...]:
    """Bodies (of ``br.Articulation.from_newton(model)``) whose joints are locked.

    Args:
        locked_joints: Joint names (full label or its last path component) or Newton joint indices.

    Raises:
        ValueError: Naming a joint the model does not have.
    """
    if locked_joints is None:
        return ()
    if isinstance(locked_joints, (str, int)):
        locked_joints = [locked_joints]
    full = br.Articulation.from_newton(model)
    child = model.joint_child.numpy()
    names = list(full.joint_names)
    short = {}
    for b, n in enumerate(names):
        short.setdefault(n.rsplit("/", 1)[-1], []).append(b)
    bodies = []
    for key in locked_joints:
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            if not 0 <= int(key) < model.joint_count:
                raise ValueError(f"locked joint {int(key)} does not exist: the model has joints 0..{model.joint_count - 1}")
            b = int(child[int(key)])
        elif isinstance(key, str):
            if key in names:
                b = names.index(key)
            elif len(short.get(key, ())) == 1:
                b = short[key][0]
            elif key in short:
                raise ValueError(f"locked joint {key!r} is ambiguous; use its full label ({', '.join(names[b] for b in short[key])})")
            else:
                close = difflib.get_close_matches(key, list(short) + names, n=3)
                hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
                raise ValueError(f"locked joint {key!r} does not exist in this model{hint}")
        else:
            raise TypeError(f"locked joint {key!r}: give a joint name or a Newton joint index")
        bodies.append(b)
    return tuple(sorted(set(bodies)))


def locked_dof_mask(model, locked_joints) -> np.ndarray:
    """``[joint_dof_count]`` bool, ``True`` for the dofs that are optimized (Newton's ``joint_dof_mask``)."""
    full = br.Articulation.from_newton(model)
    mask = np.ones(model.joint_dof_count, bool)
    for b in resolve_locked_joints(model, locked_joints):
        mask[full.dof_start[b] : full.dof_start[b] + full.dof_width[b]] = False
    return mask


def _objective_label(k: int, obj) -> str:
    return f"objective {k} ({type(obj).__name__})"


def validate_objectives(model, objectives) -> None:
    """Check every objective's link, targets and parameters on the host, before any kernel launch.

    Raises:
        ValueError: Naming the objective and the offending link, target (NaN/inf) or parameter.
    """
    full = br.Articulation.from_newton(model)
    for k, obj in enumerate(objectives):
        what = _objective_label(k, obj)
        if isinstance(obj, (IKObjectivePosition, IKObjectiveRotation)):
            link = obj.link_index
            if isinstance(link, bool) or not isinstance(link, (int, np.integer)) or not 0 <= int(link) < full.n_bodies:
                raise ValueError(f"{what}: link {link!r} is not a body of this robot (bodies 0..{full.n_bodies - 1})")
            arr = obj.target_positions if isinstance(obj, IKObjectivePosition) else obj.target_rotations
            t = _host(arr).astype(np.float64)
            bad = np.flatnonzero(~np.isfinite(t).reshape(len(t), -1).all(axis=1))
            if bad.size:
                raise ValueError(f"{what} on link {full.body_names[int(link)]!r}: targets of problems {bad[:8].tolist()} are not finite")
            if isinstance(obj, IKObjectiveRotation):
                norms = np.linalg.norm(t, axis=-1)
                if np.any(np.abs(norms - 1.0) > 1e-3):
                    raise ValueError(f"{what} on link {full.body_names[int(link)]!r}: target quaternions must be unit (x, y, z, w)")
                if not obj.canonicalize_quat_err:
                    raise ValueError(f"{what}: canonicalize_quat_err=False is not supported by IKOptimizerBranch (its rotation residual is the short arc)")
        elif isinstance(obj, IKObjectiveJointLimit):
            if obj.n_dofs != model.joint_dof_count:
                raise ValueError(f"{what}: limits for {obj.n_dofs} dofs; the model has {model.joint_dof_count}")
        elif isinstance(obj, IKObjectivePosture):
            obj.validate(model)
        else:
            raise TypeError(
                f"{what}: IKOptimizerBranch states IKObjectivePosition, IKObjectiveRotation, IKObjectiveJointLimit and "
                f"IKObjectivePosture as residual terms; {type(obj).__name__} has no term"
            )


def reduced_articulation(full: br.Articulation, locked: Sequence[int]) -> tuple[br.Articulation, np.ndarray]:
    """The articulation with the joints of bodies ``locked`` made fixed (width 0), and for every dof
    of its dof vector the Newton dof it stands for (``reduced -> full``, int32)."""
    if not locked:
        return full, np.arange(full.n_dofs, dtype=np.int32)
    width = [0 if b in locked else w for b, w in enumerate(full.dof_width)]
    moving = sorted((full.dof_start[b], b) for b in range(full.n_bodies) if width[b])
    start, red_to_full, pos = [0] * full.n_bodies, [], 0
    for s, b in moving:  # keep Newton's dof order
        start[b] = pos
        red_to_full.extend(range(s, s + width[b]))
        pos += width[b]
    types = tuple("fixed" if b in locked else t for b, t in enumerate(full.joint_types))
    robot = br.Articulation(parent=full.parent, dof_width=tuple(width), body_names=full.body_names,
                            joint_names=full.joint_names, joint_types=types, dof_start=tuple(start))
    return robot, np.asarray(red_to_full, np.int32)


SPECIALIZE_MAX_DOFS = 32  # on the CPU, above this the plan-specialised serial module takes minutes to compile cold


def default_configuration(n_dofs: int, n_batch: int, device=None) -> tuple[str, str, bool]:
    """``(order, schedule, specialize)`` by default: the tree plan under the plan-specialised serial
    schedule on CUDA and, on the CPU, up to ``SPECIALIZE_MAX_DOFS`` solved dofs; above that on the CPU
    the plan-specialised instance-blocks schedule.

    Measured on an NVIDIA H200 (complete 17-start solves, bench/results/h200/ik.json, seven robots,
    B = 1 .. 16384): the specialised serial kernel is the fastest branch configuration in every cell,
    3.4-8.7x faster than tree/levels (UR10 to H1). Its one-time cold compile grows with the plan
    (NVRTC for sm_90 on a 2-core CPU, bench/prebuild.py: UR10 5 s, G1 30 s, G1 with hands 207 s,
    H1 255 s; then cached). On the CPU (2 cores, LLVM, cold cache, ``newton-branch ik --device cpu
    --batch 2``) the H1's specialised serial module takes about 2 min; its specialised instance-blocks
    module, one function per front, 51 s, and solves in 51 ms against 177 ms for tree/levels (18 s
    cold); on the G1 the two specialised schedules are alike (41 s / 34 ms serial, 35 s / 35 ms
    instance blocks)."""
    del n_batch  # one rule for every batch measured so far
    if n_dofs <= SPECIALIZE_MAX_DOFS or wp.get_device(device).is_cuda:
        return "tree", "serial", True
    return "tree", "instance_blocks", True


# -- kernels of the branch optimizer --------------------------------------------------------------


@wp.struct
class _Items:
    """Residual items of Newton's residual vector, one per position/rotation objective and per
    limited or posture-weighted dof (``kind`` 0, 1, 2, 3), and a zero item (4) on every row no other
    item writes, so that one launch writes the whole residual vector."""

    kind: wp.array(dtype=wp.int32)
    row: wp.array(dtype=wp.int32)  # first row in Newton's residual vector
    body: wp.array(dtype=wp.int32)  # position, rotation
    dof: wp.array(dtype=wp.int32)  # limit, posture: Newton dof
    coord: wp.array(dtype=wp.int32)  # ... and the coordinate it reads
    weight: wp.array(dtype=wp.float32)
    point: wp.array(dtype=wp.vec3)  # position: body-frame point [m]
    frame: wp.array(dtype=wp.quat)  # rotation: body-frame offset rotation
    a: wp.array(dtype=wp.float32)  # limit: lower bound; posture: rest coordinate
    b: wp.array(dtype=wp.float32)  # limit: upper bound
    target: wp.array(dtype=wp.int32)  # position, rotation: flat target index of row 0
    stride: wp.array(dtype=wp.int32)  # ... its increment per row


@wp.func
def _item_residual(
    items: _Items,
    k: int,
    i: int,
    body_q: wp.array2d(dtype=wp.transform),
    joint_q: wp.array2d(dtype=wp.float32),
    tgt_pos: wp.array(dtype=wp.vec3),
    tgt_rot: wp.array(dtype=wp.quat),
) -> wp.vec3:
    """Weighted residual of item ``k`` of row ``i`` (rows 1 and 2 zero for limit, posture and zero items)."""
    kind = items.kind[k]
    w = items.weight[k]
    if kind == 4:
        return wp.vec3(0.0, 0.0, 0.0)
    if kind >= 2:
        q = joint_q[i, items.coord[k]]
        if kind == 2:
            return wp.vec3(w * limit_violation(q, 0.0, items.a[k], items.b[k]), 0.0, 0.0)
        return wp.vec3(w * posture_error(q, 0.0, items.a[k]), 0.0, 0.0)
    s = Body()
    s.pose = body_q[i, items.body[k]]
    t = items.target[k] + i * items.stride[k]
    if kind == 0:
        return w * position_error(s, tgt_pos[t], items.point[k])
    return w * rotation_error(s, tgt_rot[t], items.frame[k])


@wp.kernel
def _residuals_kernel(
    items: _Items,
    body_q: wp.array2d(dtype=wp.transform),
    joint_q: wp.array2d(dtype=wp.float32),
    tgt_pos: wp.array(dtype=wp.vec3),
    tgt_rot: wp.array(dtype=wp.quat),
    residuals: wp.array2d(dtype=wp.float32),
):
    """Newton's residual vector ``(rows, n_residuals)``: one thread per (row, item)."""
    i, k = wp.tid()
    r = _item_residual(items, k, i, body_q, joint_q, tgt_pos, tgt_rot)
    o = items.row[k]
    residuals[i, o] = r[0]
    if items.kind[k] < 2:
        residuals[i, o + 1] = r[1]
        residuals[i, o + 2] = r[2]


@wp.kernel
def _refresh_kinematics(
    select: int,
    accept: wp.array(dtype=wp.int32),
    body_q_proposed: wp.array2d(dtype=wp.transform),
    joint_type: wp.array(dtype=wp.int32),
    joint_parent: wp.array(dtype=wp.int32),
    joint_child: wp.array(dtype=wp.int32),
    joint_q_start: wp.array(dtype=wp.int32),
    joint_qd_start: wp.array(dtype=wp.int32),
    joint_axis: wp.array(dtype=wp.vec3),
    joint_dof_dim: wp.array2d(dtype=wp.int32),
    joint_X_p: wp.array(dtype=wp.transform),
    joint_q: wp.array2d(dtype=wp.float32),
    full_to_red: wp.array(dtype=wp.int32),
    dof_coord: wp.array(dtype=wp.int32),
    body_q: wp.array2d(dtype=wp.transform),
    S: wp.array2d(dtype=wp.spatial_vector),
    q_red: wp.array2d(dtype=wp.float32),
    S_red: wp.array2d(dtype=wp.spatial_vector),
):
    """The kinematics at the current coordinates, one thread per (row, joint), in one launch.

    Poses: with ``select``, rows whose last step was accepted take the proposed step's FK poses
    (``joint_q`` is that step's coordinates, bit for bit); other rows keep ``body_q``, the FK of
    unchanged coordinates. Then Newton's world-frame motion subspaces ``S`` (as
    ``_compute_motion_subspace_2d``) and the solved dofs' coordinates and subspaces ``q_red``, ``S_red``.
    Reads of ``body_q`` happen only on rows that no thread writes.
    """
    i, j = wp.tid()
    take = select != 0 and accept[i] != 0
    child = joint_child[j]
    if take:
        body_q[i, child] = body_q_proposed[i, child]
    parent = joint_parent[j]
    X_wpj = joint_X_p[j]
    if parent >= 0:
        if take:
            X_wpj = body_q_proposed[i, parent] * X_wpj
        else:
            X_wpj = body_q[i, parent] * X_wpj
    qd_start = joint_qd_start[j]
    row = S[i]
    if joint_type[j] == JointType.FREE or joint_type[j] == JointType.DISTANCE:
        write_free_distance_motion_subspace(X_wpj, wp.transform_get_translation(X_wpj), qd_start, row)
    else:
        jcalc_motion_subspace(joint_type[j], joint_axis, joint_q[i], joint_dof_dim[j, 0], joint_dof_dim[j, 1], X_wpj,
                              wp.transform_identity(), wp.vec3(), joint_q_start[j], qd_start, row)
    for d in range(qd_start, joint_qd_start[j + 1]):
        k = full_to_red[d]
        if k >= 0:
            q_red[i, k] = joint_q[i, dof_coord[d]]
            S_red[i, k] = row[d]


@wp.kernel
def _gather_rest(rest_pose: wp.array(dtype=wp.float32), coord: wp.array(dtype=wp.int32), item: wp.array(dtype=wp.int32),
                 term: wp.array(dtype=wp.int32), item_a: wp.array(dtype=wp.float32), term_rest: wp.array(dtype=wp.float32)):
    """A posture objective's rest coordinates into its residual items and its term (``term`` -1: locked dof)."""
    j = wp.tid()
    r = rest_pose[coord[j]]
    item_a[item[j]] = r
    if term[j] >= 0:
        term_rest[term[j]] = r


@wp.kernel
def _gather_positions(src: wp.array(dtype=wp.vec3), problem: wp.array(dtype=wp.int32), first: int, stride: int,
                      out: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    out[first + i * stride] = src[problem[i]]


@wp.kernel
def _gather_rotations(src: wp.array(dtype=wp.vec4), problem: wp.array(dtype=wp.int32), first: int, stride: int,
                      out: wp.array(dtype=wp.quat)):
    i = wp.tid()
    v = src[problem[i]]
    out[first + i * stride] = wp.quat(v[0], v[1], v[2], v[3])


FINISH_LANES = 32  # threads per row of _finish_step_tiled (one warp)
FINISH_TILED_MAX_ROWS = 8192  # above this, one thread per row is faster (NVIDIA H100, bench/results/h100)


@wp.func
def _finish_row(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), dq: wp.array2d(dtype=wp.float32),
                i: int, lane: int, lanes: int) -> float:
    """Row ``i``, words ``lane, lane + lanes, ..``: scatter the solved step (dof ``k`` at
    ``work[i, dof_word[k]]``, ``Step.dof_words``) into Newton's dof vector (exact zeros on locked
    dofs) and return this lane's share of native's predicted reduction ``0.5 dz^T (lambda dz - g)``.
    With ``(J^T J + lambda I) dz = -g`` that is ``0.5 (lambda |dz|^2 + g^T H^-1 g)``, and
    ``g^T H^-1 g = |y|^2`` for the factorization's forward-substitution vector ``y`` (at
    ``work[i, y_word[k]]``, ``Step.decrement_words``)."""
    sq = wp.float32(0.0)
    for d in range(lane, full_to_red.shape[0], lanes):
        k = full_to_red[d]
        v = wp.float32(0.0)
        if k >= 0:
            v = work[i, dof_word[k]]
        dq[i, d] = v
        sq += v * v
    dec = wp.float32(0.0)
    for k in range(lane, y_word.shape[0], lanes):
        y = work[i, y_word[k]]
        dec += y * y
    return 0.5 * (lam[i] * sq + dec)


@wp.kernel
def _finish_step(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                 full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), dq: wp.array2d(dtype=wp.float32),
                 pred: wp.array(dtype=wp.float32)):
    """One thread per row (``_finish_row``): for many rows."""
    i = wp.tid()
    pred[i] = _finish_row(work, dof_word, y_word, full_to_red, lam, dq, i, 0, 1)


@wp.kernel(module="unique")  # its own module: launched at block_dim 32, which would compile the whole module again
def _finish_step_tiled(work: wp.array2d(dtype=wp.float32), dof_word: wp.array(dtype=wp.int32), y_word: wp.array(dtype=wp.int32),
                       full_to_red: wp.array(dtype=wp.int32), lam: wp.array(dtype=wp.float32), dq: wp.array2d(dtype=wp.float32),
                       pred: wp.array(dtype=wp.float32)):
    """One block of ``FINISH_LANES`` threads per row (``wp.launch_tiled``), summed by one block
    reduction: a row waits for about one load instead of one per word. For few rows, where latency
    is the cost (H100, G1 B = 16: 6 us per call against 19 us for one thread per row)."""
    i, lane = wp.tid()
    total = wp.tile_sum(wp.tile(_finish_row(work, dof_word, y_word, full_to_red, lam, dq, i, lane, wp.block_dim())))
    if lane == 0:
        pred[i] = wp.tile_extract(total, 0)


# -- the optimizer --------------------------------------------------------------------------------


class IKOptimizerBranch(IKOptimizerLM):
    """``IKOptimizerLM`` whose residual evaluation, Jacobian step and linear solve are BRANCH's.

    Args:
        model, n_batch, objectives, lambda_initial, lambda_factor, lambda_min, lambda_max, rho_min,
        problem_idx: As ``IKOptimizerLM`` (objectives: ``IKObjectivePosition``,
            ``IKObjectiveRotation``, ``IKObjectiveJointLimit``, ``IKObjectivePosture``).
        locked_joints: Joint names or Newton joint indices held fixed: removed from the solve.
        order: Elimination plan, ``"tree"`` or ``"dense"`` (default from ``default_configuration``).
        schedule: ``"serial"``, ``"levels"``, ``"paths"``, ``"instance_blocks"``, ``"cooperative"`` or ``"fused"`` (default from
            ``default_configuration``).
        schedule_options: Keyword arguments of the ``br.Schedule`` constructor (instance_blocks: ``k``;
            cooperative, fused: ``block_dim``).
        specialize: Plan-specialised kernels (``br.compile(..., specialize=True)``; serial,
            instance_blocks, cooperative and fused schedules).
            Default: ``default_configuration``'s when no schedule is given, else ``False``.

    Raises:
        ValueError: Before any kernel launch, naming the item: an unknown link or locked joint,
            non-finite targets, an unknown order or schedule.
        TypeError: For an objective type without a term (named).

    Attributes:
        problem, plan, solver: The ``br.Problem``, its plan and the compiled solver.
        u, x: Tangents (of the solved dofs) and twists of the problem.
        locked_bodies: Bodies whose joints are locked.
    """

    _branch_cache: ClassVar[dict] = {}

    def __new__(cls, model, n_batch, objectives, *args, **kwargs):
        # IKOptimizerLM.__new__ returns an instance of a cached class derived from IKOptimizerLM itself,
        # which would drop this subclass. Take Newton's specialised kernels from that class (validating
        # the model as native does) and build our own class on top of ``cls``, with its own cache.
        base = type(IKOptimizerLM.__new__(IKOptimizerLM, model, n_batch, objectives))
        key = (cls, base)
        spec = IKOptimizerBranch._branch_cache.get(key)
        if spec is None:
            ns = {name: staticmethod(getattr(base, name)) for name in _HELPERS}
            ns["__module__"] = cls.__module__
            ns["__doc__"] = cls.__doc__
            spec = type(f"{cls.__name__}_{base.__name__}", (cls,), ns)
            IKOptimizerBranch._branch_cache[key] = spec
        return object.__new__(spec)

    def __init__(
        self,
        model,
        n_batch: int,
        objectives,
        lambda_initial: float = 0.1,
        lambda_factor: float = 2.0,
        lambda_min: float = 1e-5,
        lambda_max: float = 1e10,
        rho_min: float = 1e-3,
        *,
        problem_idx=None,
        locked_joints=None,
        order: str | None = None,
        schedule: str | None = None,
        schedule_options: dict | None = None,
        specialize: bool | None = None,
    ):
        objectives = list(objectives)
        validate_objectives(model, objectives)
        self.locked_bodies = resolve_locked_joints(model, locked_joints)
        full = br.Articulation.from_newton(model)
        robot, red_to_full = reduced_articulation(full, self.locked_bodies)
        if robot.n_dofs == 0:
            raise ValueError("IKOptimizerBranch: every joint is locked; nothing to solve")
        d_order, d_schedule, d_specialize = default_configuration(robot.n_dofs, n_batch, model.device)
        if specialize is None:  # the default configuration's, unless a schedule was chosen
            specialize = d_specialize if schedule is None else False
        if schedule is None and specialize:
            schedule = "serial"  # the one schedule with a plan-specialised variant
        order, schedule = order or d_order, schedule or d_schedule
        if order not in ORDERS:
            raise ValueError(f"IKOptimizerBranch: order {order!r}; choose one of {', '.join(ORDERS)}")
        if schedule not in SCHEDULES:
            raise ValueError(f"IKOptimizerBranch: schedule {schedule!r}; choose one of {', '.join(SCHEDULES)}")
        if specialize and schedule not in SPECIALIZED_SCHEDULES:
            raise ValueError(f"IKOptimizerBranch: specialize=True needs one of the schedules {', '.join(SPECIALIZED_SCHEDULES)} (got {schedule!r})")
        self.specialize = bool(specialize)
        super().__init__(model, n_batch, objectives, lambda_initial, IKJacobianType.ANALYTIC, lambda_factor,
                         lambda_min, lambda_max, rho_min, problem_idx=problem_idx)
        self.order, self.schedule_kind = order, schedule
        self._iteration = 0  # of the LM iteration running (_step), for the kinematics refresh
        self.jacobian = wp.zeros((n_batch, 1, 1), dtype=wp.float32, device=self.device)  # never formed
        self._build(full, robot, red_to_full, schedule_options or {})

    # -- construction ------------------------------------------------------------------------------
    def _build(self, full: br.Articulation, robot: br.Articulation, red_to_full: np.ndarray, schedule_options: dict):
        dev, B = self.device, self.n_batch
        n_red = robot.n_dofs
        full_to_red = np.full(full.n_dofs, -1, np.int32)
        full_to_red[red_to_full] = np.arange(n_red, dtype=np.int32)
        dof_coord = dof_coordinates(self.model)
        self._full_to_red = wp.array(full_to_red, dtype=wp.int32, device=dev)
        self._dof_coord = wp.array(dof_coord, dtype=wp.int32, device=dev)
        self._q_red = wp.zeros((B, n_red), dtype=wp.float32, device=dev)
        self._S_red = wp.zeros((B, n_red), dtype=wp.spatial_vector, device=dev)
        self._body_q_proposed = wp.zeros_like(self.body_q)  # FK of the proposed step (_residuals_analytic)

        u = br.tangents(robot, instances=B, q=self._q_red)
        x = br.twists(u, pose=self.body_q, S=self._S_red)
        prob = br.Problem()
        items = {k: [] for k in ("kind", "row", "body", "dof", "coord", "weight", "point", "frame", "a", "b", "target", "stride")}

        def item(kind, row, weight, body=0, dof=0, point=(0.0, 0.0, 0.0), frame=(0.0, 0.0, 0.0, 1.0), a=0.0, b=0.0, target=0, stride=0):
            for name, v in (("kind", kind), ("row", row), ("weight", weight), ("body", body), ("dof", dof), ("coord", dof_coord[dof]),
                            ("point", point), ("frame", frame), ("a", a), ("b", b), ("target", target), ("stride", stride)):
                items[name].append(v)

        # Position and rotation objectives: one term per group of objectives on distinct links; each
        # group's targets are a contiguous (B, E) block of one flat array, gathered per step.
        self._gathers = []
        self._rest_gathers = []  # posture objectives: (objective, coordinate, item, term index per weighted dof, term rest)
        flat = {}
        for kind, cls in ((0, IKObjectivePosition), (1, IKObjectiveRotation)):
            objs = [(k, o) for k, o in enumerate(self.objectives) if isinstance(o, cls)]
            groups = []
            for k, o in objs:
                g = next((g for g in groups if all(p.link_index != o.link_index for _, p in g)), None)
                if g is None:
                    groups.append(g := [])
                g.append((k, o))
            dtype = wp.vec3 if kind == 0 else wp.quat
            store = wp.zeros(max(B * len(objs), 1), dtype=dtype, device=dev)
            flat[kind] = store
            base = 0
            for gi, g in enumerate(groups):
                E = len(g)
                block = store[base : base + B * E].reshape((B, E))
                links = [int(o.link_index) for _, o in g]
                weights = np.array([o.weight for _, o in g], np.float32)
                for col, (k, o) in enumerate(g):
                    first = base + col
                    if kind == 0:
                        item(0, self.residual_offsets[k], o.weight, body=int(o.link_index), point=tuple(o.link_offset), target=first, stride=E)
                        self._gathers.append((_gather_positions, o.target_positions, first, E))
                    else:
                        item(1, self.residual_offsets[k], o.weight, body=int(o.link_index), frame=tuple(o.link_offset_rotation), target=first, stride=E)
                        self._gathers.append((_gather_rotations, o.target_rotations, first, E))
                if kind == 0:
                    offsets = np.array([tuple(o.link_offset) for _, o in g], np.float32)
                    prob.add(reach_newton, b=x[links], target=block, offset=offsets, weight=weights, name=f"position{gi}")
                else:
                    offsets = np.array([tuple(o.link_offset_rotation) for _, o in g], np.float32)
                    prob.add(orient, b=x[links], target=block, offset=offsets, weight=weights, name=f"rotation{gi}")
                base += B * E
        self._tgt_pos, self._tgt_rot = flat[0], flat[1]

        # Joint limits and posture: one term each over the solved dofs they weigh.
        for k, o in enumerate(self.objectives):
            if isinstance(o, IKObjectiveJointLimit):
                lo, hi = o.joint_limit_lower.numpy(), o.joint_limit_upper.numpy()
                dofs = [d for d in range(full.n_dofs) if dof_coord[d] >= 0 and hi[d] - lo[d] <= _NO_LIMIT_SPAN]
                for d in dofs:
                    item(2, self.residual_offsets[k] + d, o.weight, dof=d, a=lo[d], b=hi[d])
                solved = [d for d in dofs if full_to_red[d] >= 0]
                if solved:
                    prob.add(limit_newton, d=u.dofs[[int(full_to_red[d]) for d in solved]], lo=lo[solved].astype(np.float32),
                             hi=hi[solved].astype(np.float32), weight=float(o.weight), name=f"limit{k}")
            elif isinstance(o, IKObjectivePosture):
                dofs = [d for d in range(full.n_dofs) if o.weights[d] != 0]
                item_of = {}
                for d in dofs:
                    item_of[d] = len(items["kind"])
                    item(3, self.residual_offsets[k] + d, o.weights[d], dof=d, a=o.rest_pose[dof_coord[d]])
                solved = [d for d in dofs if full_to_red[d] >= 0]
                rest = wp.array(o.rest_pose[dof_coord[solved]] if solved else np.zeros(1, np.float32), dtype=wp.float32, device=dev)
                if solved:  # the rest pose by reference: gathered from the objective at every solve
                    prob.add(posture, d=u.dofs[[int(full_to_red[d]) for d in solved]], rest=rest,
                             weight=o.weights[solved], name=f"posture{k}")
                if dofs:
                    term_of = {d: j for j, d in enumerate(solved)}
                    self._rest_gathers.append((o, *(wp.array(np.asarray(v, np.int32), dtype=wp.int32, device=dev) for v in (
                        [dof_coord[d] for d in dofs], [item_of[d] for d in dofs], [term_of.get(d, -1) for d in dofs])), rest))
        prob.add(br.damping(u, weight=br.per_instance(self.lambda_values)), name="damping")
        # a zero item on every row no objective item writes (unlimited or unweighted dofs), so that the
        # residual kernel writes Newton's whole vector and needs no zero fill
        written = {r + j for kind, r in zip(items["kind"], items["row"]) for j in range(3 if kind < 2 else 1)}
        for r in range(self.n_residuals):
            if r not in written:
                item(4, r, 0.0)

        self._items = _Items()
        for name, dtype in (("kind", wp.int32), ("row", wp.int32), ("body", wp.int32), ("dof", wp.int32), ("coord", wp.int32),
                            ("weight", wp.float32), ("point", wp.vec3), ("frame", wp.quat), ("a", wp.float32), ("b", wp.float32),
                            ("target", wp.int32), ("stride", wp.int32)):
            vals = items[name] or [{"point": (0.0, 0.0, 0.0), "frame": (0.0, 0.0, 0.0, 1.0)}.get(name, 0)]
            setattr(self._items, name, wp.array(np.asarray(vals, dtype=np.int32 if dtype is wp.int32 else np.float32), dtype=dtype, device=dev))
        self._n_items = len(items["kind"])
        self.problem, self.u, self.x = prob, u, x
        self.plan = br.plan(prob, getattr(br.order, self.order)(u))
        sched = getattr(br.Schedule, self.schedule_kind)(self.plan, **schedule_options)
        self.solver = br.compile(self.plan, sched, device=dev, specialize=self.specialize)

    # -- overrides ---------------------------------------------------------------------------------
    def step(self, joint_q_in, joint_q_out, iterations: int = 10, step_size: float = 1.0) -> None:
        """``IKOptimizerLM.step``, after gathering the objectives' current targets per row."""
        self._gather_objective_values()
        super().step(joint_q_in, joint_q_out, iterations=iterations, step_size=step_size)

    def compute_costs(self, joint_q):
        """``IKOptimizerLM.compute_costs``, after gathering the objectives' current targets per row."""
        self._gather_objective_values()
        return super().compute_costs(joint_q)

    def _step(self, joint_q, step_size: float = 1.0, iteration: int = 0) -> None:
        """``IKOptimizerLM._step``; remembers the iteration for the kinematics refresh of ``_jacobian_at``."""
        self._iteration = iteration
        super()._step(joint_q, step_size=step_size, iteration=iteration)

    def _residuals_analytic(self, ctx) -> None:
        """Newton's FK, then every residual of Newton's vector in one launch from the terms' definitions.
        The proposed step's poses go to their own buffer, so the current poses stay valid for rows that
        reject it (``_jacobian_at``)."""
        proposed = ctx.residuals.ptr == self.residuals_proposed.ptr
        body_q = self._body_q_proposed if proposed else self.body_q
        self._fk_two_pass(self.model, ctx.joint_q, body_q, ctx.fk_X_local, ctx.joint_q.shape[0])
        if self._n_items:  # the items cover every row
            wp.launch(_residuals_kernel, dim=(ctx.joint_q.shape[0], self._n_items), device=self.device,
                      inputs=[self._items, body_q, ctx.joint_q, self._tgt_pos, self._tgt_rot],
                      outputs=[ctx.residuals])

    _residuals_autodiff = _residuals_analytic

    def _jacobian_at(self, ctx):
        """Refresh the kinematics at ``ctx.joint_q`` (poses, motion subspaces, dof coordinates; one launch)
        and linearize every term into the solver's slots; the dense Jacobian is never formed.

        Iteration 0 follows the residual evaluation at ``ctx.joint_q``, so ``body_q`` is current; later
        iterations take each row's poses from the proposed step's FK where that step was accepted."""
        m = self.model
        select = 0 if self._iteration == 0 else 1
        wp.launch(_refresh_kinematics, dim=(ctx.joint_q.shape[0], m.joint_count), device=self.device,
                  inputs=[select, self.accept_flags, self._body_q_proposed, m.joint_type, m.joint_parent, m.joint_child,
                          m.joint_q_start, m.joint_qd_start, m.joint_axis, m.joint_dof_dim, m.joint_X_p, ctx.joint_q,
                          self._full_to_red, self._dof_coord],
                  outputs=[self.body_q, self.joint_S_s, self._q_red, self._S_red])
        self.solver.linearize()
        return ctx.jacobian_out

    def _solve_tiled(self, jacobian, residuals, lambda_values, dq_dof, pred_reduction) -> None:
        """The damped step ``dz = -(J^T J + lambda I)^-1 J^T r`` from the compiled (plan, schedule), scattered
        from the solver's workspace into ``dq_dof``, and native's predicted reduction into ``pred_reduction``."""
        step = self.solver.step()
        work, dof_word = step.dof_words(self.u)
        _, y_word = step.decrement_words()
        args = {"device": self.device, "inputs": [work, dof_word, y_word, self._full_to_red, lambda_values], "outputs": [dq_dof, pred_reduction]}
        if self.n_batch <= FINISH_TILED_MAX_ROWS:
            wp.launch_tiled(_finish_step_tiled, dim=[self.n_batch], block_dim=FINISH_LANES, **args)
        else:
            wp.launch(_finish_step, dim=self.n_batch, **args)

    def _gather_objective_values(self) -> None:
        """The objectives' current targets per row, and posture rest poses, into the arrays the residual
        kernel and the solver's terms read."""
        for kernel, src, first, stride in self._gathers:
            wp.launch(kernel, dim=self.n_batch, device=self.device, inputs=[src, self.problem_idx, first, stride],
                      outputs=[self._tgt_pos if kernel is _gather_positions else self._tgt_rot])
        for o, coord, item_index, term_index, rest in self._rest_gathers:
            wp.launch(_gather_rest, dim=coord.shape[0], device=self.device, inputs=[o._rest, coord, item_index, term_index],
                      outputs=[self._items.a, rest])


# -- multi-start solving --------------------------------------------------------------------------


@wp.kernel
def _sample_starts(
    joint_q_in: wp.array2d(dtype=wp.float32),
    n_seeds: int,
    keep_first: int,
    lower: wp.array(dtype=wp.float32),
    upper: wp.array(dtype=wp.float32),
    sampled: wp.array(dtype=wp.int32),
    base_seed: wp.array(dtype=wp.uint32),
    joint_q_out: wp.array2d(dtype=wp.float32),
):
    """Starts ``(n_problems * n_seeds, n_coords)``: coordinate ``c`` of seed ``s`` is uniform in
    ``[lower_c, upper_c)`` where ``sampled[c]`` (and not ``s == 0`` with ``keep_first``), else the input's."""
    e = wp.tid()
    p = e // n_seeds
    s = e - p * n_seeds
    n = joint_q_in.shape[1]
    for c in range(n):
        v = joint_q_in[p, c]
        if sampled[c] != 0 and (keep_first == 0 or s != 0):
            state = wp.rand_init(wp.int32(base_seed[0]), e * n + c)
            v = lower[c] + wp.randf(state) * (upper[c] - lower[c])
        joint_q_out[e, c] = v


class MultiStartIK(IKSolver):
    """Batched multi-start IK: Newton's ``IKSolver`` with either optimizer and the paper's sampler.

    ``n_problems`` problems x ``starts`` starts run ``iterations`` LM iterations each; the best start
    per problem by cost is kept (``IKSolver.step``'s selection). The sampler draws, per problem, seed
    0 as the input pose (``sampler="protocol"``; ``"uniform"`` samples it too) and the others uniform
    within the joint limits. Locked joints, unbounded and multi-coordinate (free, ball) joints keep the
    input's coordinates (Newton's uniform sampler would zero a free root's quaternion).

    Args:
        model: The Newton model.
        n_problems: Problems solved together (the objectives' targets have this length).
        objectives: Newton IK objectives (see ``IKOptimizerBranch``).
        solver: ``"branch"`` (``IKOptimizerBranch``) or ``"native"`` (``IKOptimizerLM``).
        starts: Starts per problem.
        iterations: LM iterations per solve.
        sampler: ``"protocol"`` or ``"uniform"``.
        rng_seed: Seed of the sampler.
        locked_joints: Joint names or indices held fixed (branch: removed from the solve; native:
            Newton's ``joint_dof_mask``).
        posture_weights, rest_pose: Per-dof weights and rest ``joint_q`` of a posture objective
            (``IKObjectivePosture``, appended to the objectives); rest defaults to ``model.joint_q``.
        lambda_initial, lambda_factor, lambda_min, lambda_max, rho_min: LM parameters.
        **options: Branch: ``order``, ``schedule``, ``schedule_options``, ``specialize``; native: ``jacobian_mode``
            (default analytic).
    """

    def __init__(self, model, n_problems: int, objectives, *, solver: str = "branch", starts: int = 17, iterations: int = 24,
                 sampler: str = "protocol", rng_seed: int = 12345, locked_joints=None, posture_weights=None, rest_pose=None,
                 lambda_initial: float = 0.1, lambda_factor: float = 2.0, lambda_min: float = 1e-5, lambda_max: float = 1e10,
                 rho_min: float = 1e-3, **options):
        self._impl = None  # IKSolver.__getattr__ forwards to it
        if solver not in ("branch", "native"):
            raise ValueError(f"MultiStartIK: solver {solver!r}; choose 'branch' or 'native'")
        if sampler not in ("protocol", "uniform"):
            raise ValueError(f"MultiStartIK: sampler {sampler!r}; choose 'protocol' (input pose + uniform) or 'uniform'")
        if isinstance(starts, bool) or not isinstance(starts, int) or starts < 1:
            raise ValueError(f"MultiStartIK: starts must be a positive int, got {starts!r}")
        allowed = set({"branch": BRANCH_OPTIONS, "native": NATIVE_OPTIONS}[solver])
        unknown = sorted(set(options) - allowed)
        if unknown:
            raise TypeError(f"MultiStartIK(solver={solver!r}): unknown option(s) {', '.join(unknown)}; it takes {', '.join(sorted(allowed))}")
        objectives = list(objectives)
        if posture_weights is not None:
            objectives.append(IKObjectivePosture(model.joint_q if rest_pose is None else rest_pose, posture_weights))
        elif rest_pose is not None:
            raise ValueError("MultiStartIK: rest_pose needs posture_weights")
        validate_objectives(model, objectives)
        locked = resolve_locked_joints(model, locked_joints)

        self.model, self.device, self.objectives = model, model.device, objectives
        self.optimizer_type, self.sampler, self.solver_name = IKOptimizer.LM, sampler, solver
        self.n_problems, self.n_seeds, self.n_expanded = n_problems, starts, n_problems * starts
        self.n_coords, self.iterations = model.joint_coord_count, iterations
        self.noise_std = 0.0
        self._rng_seed = np.uint32(rng_seed)
        dev = self.device
        self.joint_q_expanded = wp.zeros((self.n_expanded, self.n_coords), dtype=wp.float32, device=dev)
        self.best_indices = wp.zeros(n_problems, dtype=wp.int32, device=dev)
        self._seed_state = wp.array(np.array([self._rng_seed], dtype=np.uint32), dtype=wp.uint32, device=dev)
        self._seed_tmp = wp.zeros(1, dtype=wp.uint32, device=dev)
        self.problem_idx_expanded = wp.array(np.repeat(np.arange(n_problems, dtype=np.int32), starts), dtype=wp.int32, device=dev)
        self._build_sampler(locked)

        lm = {"lambda_initial": lambda_initial, "lambda_factor": lambda_factor, "lambda_min": lambda_min, "lambda_max": lambda_max,
              "rho_min": rho_min}
        if solver == "branch":
            self._impl = IKOptimizerBranch(model, self.n_expanded, objectives, problem_idx=self.problem_idx_expanded,
                                           locked_joints=[_joint_of(model, b) for b in locked], **lm, **options)
        else:
            mask = None
            if locked:
                mask = wp.array(locked_dof_mask(model, [_joint_of(model, b) for b in locked]), dtype=wp.bool, device=dev)
            mode = options.get("jacobian_mode", IKJacobianType.ANALYTIC)
            self._impl = IKOptimizerLM(model, self.n_expanded, objectives, problem_idx=self.problem_idx_expanded,
                                       jacobian_mode=IKJacobianType(mode), joint_dof_mask=mask, **lm)
        self.costs_expanded = self._impl.costs
        self.best_costs = wp.zeros(n_problems, dtype=wp.float32, device=dev)

    def _build_sampler(self, locked):
        full = br.Articulation.from_newton(self.model)
        q_start = self.model.joint_q_start.numpy()
        body_joint = {int(c): j for j, c in enumerate(self.model.joint_child.numpy())}
        lo_d, hi_d = self.model.joint_limit_lower.numpy(), self.model.joint_limit_upper.numpy()
        lower = np.zeros(self.n_coords, np.float32)
        upper = np.zeros(self.n_coords, np.float32)
        sampled = np.zeros(self.n_coords, np.int32)
        for b in range(full.n_bodies):
            if b in locked or full.joint_types[b] not in SCALAR_JOINTS:
                continue
            c0 = int(q_start[body_joint[b]])
            for k in range(full.dof_width[b]):
                d = full.dof_start[b] + k
                lo, hi = float(lo_d[d]), float(hi_d[d])
                if np.isfinite(lo) and np.isfinite(hi) and 0.0 <= hi - lo < _SAMPLE_SPAN:
                    lower[c0 + k], upper[c0 + k], sampled[c0 + k] = lo, hi, 1
                elif full.joint_types[b] == "revolute":  # no limits: one full turn
                    lower[c0 + k], upper[c0 + k], sampled[c0 + k] = -np.pi, np.pi, 1
        self._lower = wp.array(lower, dtype=wp.float32, device=self.device)
        self._upper = wp.array(upper, dtype=wp.float32, device=self.device)
        self._sampled = wp.array(sampled, dtype=wp.int32, device=self.device)

    def _sample(self, joint_q_in) -> None:
        from newton._src.sim.ik.ik_solver import _pull_seed  # IKSolver's per-solve seed

        wp.launch(_pull_seed, dim=1, inputs=[self._seed_state], outputs=[self._seed_tmp], device=self.device)
        wp.launch(_sample_starts, dim=self.n_expanded, device=self.device,
                  inputs=[joint_q_in, self.n_seeds, int(self.sampler == "protocol"), self._lower, self._upper, self._sampled, self._seed_tmp],
                  outputs=[self.joint_q_expanded])

    def step(self, joint_q_in, joint_q_out, iterations: int | None = None, step_size: float = 1.0) -> None:
        """``IKSolver.step`` (sample, reset, optimize, cost, select); ``iterations`` defaults to the constructor's.
        Also writes each problem's selected cost into ``best_costs``."""
        super().step(joint_q_in, joint_q_out, iterations=self.iterations if iterations is None else iterations, step_size=step_size)
        wp.launch(_best_costs, dim=self.n_problems, device=self.device,
                  inputs=[self.costs_expanded, self.best_indices, self.n_seeds], outputs=[self.best_costs])

    def solve(self, joint_q_in, joint_q_out=None):
        """Run ``step`` from ``joint_q_in`` (``(n_problems, n_coords)``, array-like); returns ``joint_q_out``."""
        if not isinstance(joint_q_in, wp.array):
            joint_q_in = wp.array(np.ascontiguousarray(joint_q_in, dtype=np.float32), dtype=wp.float32, device=self.device)
        if joint_q_out is None:
            joint_q_out = wp.zeros((self.n_problems, self.n_coords), dtype=wp.float32, device=self.device)
        self.step(joint_q_in, joint_q_out)
        return joint_q_out


@wp.kernel
def _best_costs(costs: wp.array(dtype=wp.float32), best: wp.array(dtype=wp.int32), n_seeds: int, out: wp.array(dtype=wp.float32)):
    p = wp.tid()
    if n_seeds == 1:
        out[p] = costs[p]
    else:
        out[p] = costs[p * n_seeds + best[p]]


def _joint_of(model, body: int) -> int:
    """The Newton joint whose child is ``body``."""
    child = model.joint_child.numpy()
    return int(np.flatnonzero(child == body)[0])


# -- the solve entry point, metrics and the gate ---------------------------------------------------


@dataclass
class IKResult:
    """A multi-start solve: ``joint_q`` ``(n_problems, n_coords)``, best ``costs`` ``(n_problems,)`` (numpy), and the solver."""

    joint_q: np.ndarray
    costs: np.ndarray
    solver: MultiStartIK


def make_objectives(model, links, positions, rotations=None, *, offsets=None, rotation_offsets=None, position_weight: float = 1.0,
                    rotation_weight: float = 1.0, limit_weight: float | None = 10.0):
    """Newton objectives for ``n`` problems on end-effectors ``links`` (names or body indices).

    Args:
        positions: Target positions [m], ``(n, E, 3)``.
        rotations: Target quaternions ``(x, y, z, w)``, ``(n, E, 4)``, or ``None``.
        offsets: Body-frame points ``(E, 3)`` [m]; rotation_offsets: body-frame rotations ``(E, 4)``.
        limit_weight: Weight of an ``IKObjectiveJointLimit`` on the model's limits, or ``None``.

    Raises:
        ValueError: For an unknown link, wrong shapes or non-finite targets (naming the link).
    """
    full = br.Articulation.from_newton(model)
    links = [links] if isinstance(links, (str, int)) else list(links)
    bodies = []
    for link in links:
        try:
            bodies.append(full.body_index(link))
        except (ValueError, IndexError, TypeError) as exc:
            raise ValueError(f"link {link!r}: {exc}") from None
    E = len(bodies)
    positions = np.asarray(positions, np.float32)
    if positions.ndim != 3 or positions.shape[1:] != (E, 3):
        raise ValueError(f"positions must have shape (n, {E}, 3) for links {links}, got {positions.shape}")
    n = positions.shape[0]
    if rotations is not None:
        rotations = np.asarray(rotations, np.float32)
        if rotations.shape != (n, E, 4):
            raise ValueError(f"rotations must have shape ({n}, {E}, 4), got {rotations.shape}")
    for e, link in enumerate(links):
        for what, arr in (("position", positions), ("rotation", rotations)):
            if arr is not None and not np.all(np.isfinite(arr[:, e])):
                bad = np.flatnonzero(~np.isfinite(arr[:, e]).all(axis=-1))
                raise ValueError(f"{what} targets of link {link!r} are not finite (problems {bad[:8].tolist()})")
    offsets = np.zeros((E, 3), np.float32) if offsets is None else np.asarray(offsets, np.float32).reshape(E, 3)
    rot_off = np.tile(np.float32([0, 0, 0, 1]), (E, 1)) if rotation_offsets is None else np.asarray(rotation_offsets, np.float32).reshape(E, 4)
    dev = model.device
    objectives = []
    for e, b in enumerate(bodies):
        objectives.append(IKObjectivePosition(b, wp.vec3(*offsets[e]), wp.array(positions[:, e].copy(), dtype=wp.vec3, device=dev), weight=position_weight))
        if rotations is not None:
            objectives.append(IKObjectiveRotation(b, wp.quat(*rot_off[e]), wp.array(rotations[:, e].copy(), dtype=wp.vec4, device=dev),
                                                  weight=rotation_weight))
    if limit_weight is not None:
        objectives.append(IKObjectiveJointLimit(model.joint_limit_lower, model.joint_limit_upper, weight=limit_weight))
    return objectives


def solve(model, links, positions, rotations=None, *, solver: str = "branch", joint_q=None, starts: int = 17, iterations: int = 24,
          offsets=None, rotation_offsets=None, position_weight: float = 1.0, rotation_weight: float = 1.0,
          limit_weight: float | None = 10.0, **kwargs) -> IKResult:
    """Multi-start IK of ``n`` problems (paper protocol): targets as in ``make_objectives``, the
    solver picked by name from ``newton_branch.registry`` (``"branch"``, ``"native"``, ...).

    Args:
        joint_q: Nominal pose per problem ``(n, n_coords)`` or ``(n_coords,)`` (default ``model.joint_q``).
        **kwargs: Passed to the factory (``locked_joints``, ``posture_weights``, ``rest_pose``,
            ``rng_seed``, ``sampler``, solver options).
    """
    from newton_branch import registry

    objectives = make_objectives(model, links, positions, rotations, offsets=offsets, rotation_offsets=rotation_offsets,
                                 position_weight=position_weight, rotation_weight=rotation_weight, limit_weight=limit_weight)
    n = np.asarray(positions).shape[0]
    q0 = model.joint_q.numpy() if joint_q is None else np.asarray(joint_q, np.float32)
    q0 = np.ascontiguousarray(np.broadcast_to(q0, (n, model.joint_coord_count)), dtype=np.float32)
    ms = registry.get("ik", solver)(model, n, objectives, starts=starts, iterations=iterations, **kwargs)
    out = ms.solve(q0)
    return IKResult(out.numpy().copy(), ms.best_costs.numpy().copy(), ms)


def forward_kinematics(model, joint_q) -> np.ndarray:
    """Newton's FK of ``joint_q`` ``(n, n_coords)``: body poses ``(n, n_bodies, 7)`` (numpy)."""
    from newton._src.sim.ik.ik_common import eval_fk_batched

    q = wp.array(np.ascontiguousarray(joint_q, dtype=np.float32), dtype=wp.float32, device=model.device)
    n = q.shape[0]
    body_q = wp.zeros((n, model.body_count), dtype=wp.transform, device=model.device)
    body_qd = wp.zeros((n, model.body_count), dtype=wp.spatial_vector, device=model.device)
    qd = wp.zeros((n, model.joint_dof_count), dtype=wp.float32, device=model.device)
    eval_fk_batched(model, q, qd, body_q, body_qd)
    return body_q.numpy().copy()


def ik_metrics(model, joint_q, links, positions, rotations=None, *, offsets=None, rotation_offsets=None) -> dict:
    """Quality of IK solutions, the same for every solver.

    Returns a dict: ``position_error`` ``(n, E)`` [m], ``rotation_error`` ``(n, E)`` [rad] (if
    rotations), ``limit_violation`` ``(n,)`` [m or rad] (largest over the limited dofs), aggregates
    ``position_rms``, ``position_max``, ``rotation_rms``, ``rotation_max``, ``limit_max``, and
    ``success`` ``(n,)`` (every end-effector within 1 mm and 0.01 rad) with ``success_rate``.
    """
    full = br.Articulation.from_newton(model)
    bodies = [full.body_index(link) for link in ([links] if isinstance(links, (str, int)) else links)]
    joint_q = np.asarray(joint_q, np.float32)
    positions = np.asarray(positions, np.float64)
    E = len(bodies)
    pose = forward_kinematics(model, joint_q)[:, bodies].astype(np.float64)
    offsets = np.zeros((E, 3)) if offsets is None else np.asarray(offsets, np.float64).reshape(E, 3)
    p = pose[..., :3] + _rotate(pose[..., 3:], np.broadcast_to(offsets, pose[..., :3].shape))
    pos_err = np.linalg.norm(p - positions, axis=-1)
    out = {"position_error": pos_err, "position_rms": float(np.sqrt(np.mean(pos_err**2))), "position_max": float(pos_err.max())}
    ok = pos_err < SUCCESS_POSITION
    if rotations is not None:
        rot_off = np.tile([0.0, 0, 0, 1], (E, 1)) if rotation_offsets is None else np.asarray(rotation_offsets, np.float64).reshape(E, 4)
        actual = _qmul(pose[..., 3:], np.broadcast_to(rot_off, pose[..., 3:].shape))
        target = np.asarray(rotations, np.float64)
        target = target / np.linalg.norm(target, axis=-1, keepdims=True)
        err = _qmul(actual, target * np.array([-1.0, -1.0, -1.0, 1.0]))  # actual * target^-1
        rot_err = 2.0 * np.arctan2(np.linalg.norm(err[..., :3], axis=-1), np.abs(err[..., 3]))
        out.update(rotation_error=rot_err, rotation_rms=float(np.sqrt(np.mean(rot_err**2))), rotation_max=float(rot_err.max()))
        ok &= rot_err < SUCCESS_ROTATION
    lo, hi = model.joint_limit_lower.numpy().astype(np.float64), model.joint_limit_upper.numpy().astype(np.float64)
    coord = dof_coordinates(model)
    limited = np.flatnonzero((hi - lo <= _NO_LIMIT_SPAN) & (coord >= 0))
    q = joint_q[:, coord[limited]].astype(np.float64)
    viol = np.maximum(q - hi[limited], 0.0) + np.maximum(lo[limited] - q, 0.0)
    out["limit_violation"] = viol.max(axis=1) if limited.size else np.zeros(len(joint_q))
    out["limit_max"] = float(out["limit_violation"].max()) if len(joint_q) else 0.0
    out["success"] = ok.all(axis=1)
    out["success_rate"] = float(out["success"].mean())
    return out


GATE_RELATIVE = 2e-3
GATE_ABSOLUTE = {"position_rms": 1e-3, "position_max": 1e-3, "rotation_rms": 1e-3, "rotation_max": 1e-3, "limit_max": 1e-5}


def matched_accuracy(ours: dict, reference: dict, cost: float | None = None, reference_cost: float | None = None) -> tuple[bool, str]:
    """The matched-accuracy gate (DESIGN.md, paper Sec. V-A): the final cost within 0.2% of the
    reference's, or every quality metric within 0.2% of the reference's plus 1 mm (position RMS and
    max), 1e-3 rad (rotation), 1e-5 (joint-limit violation). Returns ``(passed, reason)``."""
    if cost is not None and reference_cost is not None and cost <= reference_cost * (1.0 + GATE_RELATIVE):
        return True, f"cost {cost:.6g} within 0.2% of the reference's {reference_cost:.6g}"
    failed = [f"{k} {ours[k]:.3g} > {reference[k]:.3g} (+0.2% +{tol:g})" for k, tol in GATE_ABSOLUTE.items()
              if k in reference and ours[k] > reference[k] * (1.0 + GATE_RELATIVE) + tol]
    if failed:
        return False, "; ".join(failed)
    return True, "every quality metric within the gate"


# a cost difference that matters problem by problem: that of one residual of the gate's 1 mm (0.5 r^2 at unit
# weight); converged problems differ by float32 rounding far below it
COST_ALLOWANCE = 0.5 * GATE_ABSOLUTE["position_max"] ** 2


def compare_problems(ours: dict, reference: dict, costs=None, reference_costs=None) -> dict:
    """Problem by problem, where two solvers' solutions of the same targets differ beyond the gate's
    allowances: the gate judges a cell by its totals and its single worst problem, so this says whether
    a failed gate is one problem or many, and which way the rest lean.

    ``ours``/``reference``: ``ik_metrics`` of the same ``n`` problems; ``costs``/``reference_costs``:
    their best costs ``(n,)`` (optional). Returns ``problems`` (n); ``worse``/``better``: problems whose
    position error (largest over the end-effectors) [m], rotation error [rad] or joint-limit violation
    exceeds the other solver's by more than 0.2% plus the gate's absolute allowance (1 mm, 1e-3 rad,
    1e-5); ``cost_worse``/``cost_better``: problems whose best cost exceeds the other's by more than
    0.2% and by more than ``COST_ALLOWANCE`` (with costs); ``worst_problem``: the problem where ``ours`` trails most in position error [m]
    and ``worst_position_excess`` that excess.
    """
    def per_problem(m, key):
        e = m.get(f"{key}_error")
        return None if e is None else np.asarray(e, np.float64).reshape(len(m["success"]), -1).max(axis=1)

    n = len(ours["success"])
    if len(reference["success"]) != n:
        raise ValueError(f"compare_problems: {n} problems against {len(reference['success'])} in the reference")
    worse = np.zeros(n, bool)
    better = np.zeros(n, bool)
    pairs = [(per_problem(ours, "position"), per_problem(reference, "position"), GATE_ABSOLUTE["position_max"]),
             (per_problem(ours, "rotation"), per_problem(reference, "rotation"), GATE_ABSOLUTE["rotation_max"]),
             (np.asarray(ours["limit_violation"], np.float64), np.asarray(reference["limit_violation"], np.float64), GATE_ABSOLUTE["limit_max"])]
    for a, b, tol in pairs:
        if a is None or b is None:
            continue
        worse |= a > b * (1.0 + GATE_RELATIVE) + tol
        better |= b > a * (1.0 + GATE_RELATIVE) + tol
    pos, ref_pos = pairs[0][0], pairs[0][1]
    excess = pos - ref_pos
    out = {"problems": n, "worse": int(worse.sum()), "better": int(better.sum()),
           "worst_problem": int(np.argmax(excess)), "worst_position_excess": float(excess.max())}
    if costs is not None and reference_costs is not None:
        c, rc = np.asarray(costs, np.float64), np.asarray(reference_costs, np.float64)
        out["cost_worse"] = int(np.sum(c > rc * (1.0 + GATE_RELATIVE) + COST_ALLOWANCE))
        out["cost_better"] = int(np.sum(rc > c * (1.0 + GATE_RELATIVE) + COST_ALLOWANCE))
    return out


def describe_problems(per_problem: dict, reference: str = "native") -> str:
    """``compare_problems``'s counts as words: "worse than native on k of n problems, better on j"."""
    return (f"worse than {reference} on {per_problem['worse']} of {per_problem['problems']} problems, "
            f"better on {per_problem['better']}")


def _qmul(a, b):
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _rotate(q, v):
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


# -- registry factories (one signature; see newton_branch.registry) --------------------------------


def branch_factory(model, n_problems: int, objectives, **kwargs) -> MultiStartIK:
    """``MultiStartIK(model, n_problems, objectives, solver="branch", **kwargs)``."""
    return MultiStartIK(model, n_problems, objectives, solver="branch", **kwargs)


def native_factory(model, n_problems: int, objectives, **kwargs) -> MultiStartIK:
    """``MultiStartIK(model, n_problems, objectives, solver="native", **kwargs)``: Newton's ``IKOptimizerLM``."""
    return MultiStartIK(model, n_problems, objectives, solver="native", **kwargs)
