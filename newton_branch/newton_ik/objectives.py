"""IK objectives: ``IKObjectivePosture`` (a ``BranchObjective``, for both optimizers), Newton's own
objectives as ``BranchObjective`` (``as_branch_objective``), the host-side validation of every objective
before any kernel launch, and ``make_objectives`` from target arrays."""

from __future__ import annotations

import numpy as np
import warp as wp

import newton_branch as br

from ._newton import IKObjectiveJointLimit, IKObjectivePosition, IKObjectiveRotation
from .model import NO_LIMIT_SPAN, SCALAR_JOINTS, dof_coordinates, host, link_bodies
from .objective import BranchObjective, Dofs, Links
from .residuals import limit_newton, posture, reach_newton, rotation_newton


class IKObjectivePosture(BranchObjective):
    """Posture (rest-pose) regularizer: one residual row per dof, ``w_d (q_c(d) - rest_c(d))``, a
    ``BranchObjective`` over the weighted dofs (residual ``posture``).

    Args:
        rest_pose: Rest joint coordinates [m or rad], shape ``[joint_coord_count]``; change it between
            solves with ``set_rest_pose`` (both optimizers read it at every solve).
        weights: Per-dof weights, shape ``[joint_dof_count]`` (copied: which dofs carry a weight is part
            of the compiled problem); zero leaves a dof free. Only one-coordinate joints (revolute,
            prismatic, D6 axes) can carry a weight.

    Works with ``IKOptimizerLM`` (analytic and autodiff Jacobians) and ``IKOptimizerBranch``.
    """

    residual = posture

    def __init__(self, rest_pose, weights):
        rest = np.array(host(rest_pose), dtype=np.float32).reshape(-1)
        w = np.array(host(weights), dtype=np.float32).reshape(-1)
        if not np.all(np.isfinite(rest)):
            raise ValueError(f"IKObjectivePosture: rest_pose has non-finite entries at coordinates {np.flatnonzero(~np.isfinite(rest)).tolist()}")
        bad = np.flatnonzero(~np.isfinite(w) | (w < 0))
        if bad.size:
            raise ValueError(f"IKObjectivePosture: posture_weights must be finite and >= 0; dofs {bad.tolist()} are not")
        dofs = np.flatnonzero(w != 0).astype(np.int32)
        self.rest_pose, self.weights, self.n_dofs = rest, w, len(w)
        self._rest = None  # the weighted dofs' rest coordinates, (E,) on the model's device (bind)
        super().__init__(d=Dofs(dofs.tolist()), rest=np.zeros(len(dofs), np.float32), weight=w[dofs], rows=dofs, dim=len(w))

    def set_rest_pose(self, rest_pose) -> None:
        """New rest coordinates (``[joint_coord_count]``, finite), used from the next solve on."""
        rest = np.array(host(rest_pose), dtype=np.float32).reshape(-1)
        if rest.shape != self.rest_pose.shape:
            raise ValueError(f"IKObjectivePosture.set_rest_pose: {rest.size} coordinates; the objective has {self.rest_pose.size}")
        if not np.all(np.isfinite(rest)):
            raise ValueError(f"IKObjectivePosture.set_rest_pose: non-finite entries at coordinates {np.flatnonzero(~np.isfinite(rest)).tolist()}")
        self.rest_pose = rest
        if self._rest is not None:
            self._rest.assign(rest[self._coords])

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

    def bind(self, model):
        """``BranchObjective.bind`` with the rest coordinates of the weighted dofs by reference."""
        self.validate(model)
        dofs = np.asarray(self.bindings["d"], np.int64)
        coords = dof_coordinates(model)[dofs]
        if self._rest is None or self._rest.device != wp.get_device(model.device) or not np.array_equal(coords, self._coords):
            self._coords = coords
            self._rest = wp.array(self.rest_pose[coords] if len(coords) else np.zeros(0, np.float32), dtype=wp.float32, device=model.device)
        self.bindings["rest"] = self._rest
        return super().bind(model)


class _JointLimit(BranchObjective):
    """Newton's ``IKObjectiveJointLimit`` as a ``BranchObjective``: its limited dofs (span at most
    ``NO_LIMIT_SPAN``) with Newton's rows (``limit_newton``), each at its dof's row; like Newton, it
    reads the coordinate ``q_start + k`` for the ``k``-th dof of any joint."""

    residual = limit_newton
    any_joint_dofs = True


def as_branch_objective(objective, model) -> BranchObjective:
    """``objective`` as a ``BranchObjective``: itself, or Newton's position, rotation and joint-limit
    objectives translated (same residual rows, weights and targets, read by reference).

    Raises:
        TypeError: For an objective type without a residual (naming it and the extension path).
    """
    if isinstance(objective, BranchObjective):
        return objective
    if isinstance(objective, IKObjectivePosition):
        return BranchObjective(reach_newton, b=Links(int(objective.link_index)), target=objective.target_positions,
                               offset=tuple(objective.link_offset), weight=float(objective.weight))
    if isinstance(objective, IKObjectiveRotation):
        return BranchObjective(rotation_newton, b=Links(int(objective.link_index)), target=objective.target_rotations,
                               offset=tuple(objective.link_offset_rotation), weight=float(objective.weight))
    if isinstance(objective, IKObjectiveJointLimit):
        lo, hi = host(objective.joint_limit_lower), host(objective.joint_limit_upper)
        coord = dof_coordinates(model)
        dofs = [d for d in range(model.joint_dof_count) if coord[d] >= 0 and hi[d] - lo[d] <= NO_LIMIT_SPAN]
        return _JointLimit(d=Dofs(dofs), lo=lo[dofs].astype(np.float32), hi=hi[dofs].astype(np.float32),
                           weight=float(objective.weight), rows=dofs, dim=objective.n_dofs)
    raise TypeError(
        f"{type(objective).__name__} has no residual term: IKOptimizerBranch states IKObjectivePosition, IKObjectiveRotation and "
        f"IKObjectiveJointLimit, and any BranchObjective (newton_branch.adapters.ik.BranchObjective: an objective stated as a "
        f"@br.residual)"
    )


def _objective_label(k: int, obj) -> str:
    return f"objective {k} ({type(obj).__name__})"


def validate_objectives(model, objectives) -> None:
    """Check every objective's link, targets and parameters on the host, before any kernel launch.

    Raises:
        ValueError: Naming the objective and the offending link, target (NaN/inf, or on another device
            than the model) or parameter.
    """
    full = br.Articulation.from_newton(model)
    for k, obj in enumerate(objectives):
        what = _objective_label(k, obj)
        if isinstance(obj, (IKObjectivePosition, IKObjectiveRotation)):
            link = obj.link_index
            if isinstance(link, bool) or not isinstance(link, (int, np.integer)) or not 0 <= int(link) < full.n_bodies:
                raise ValueError(f"{what}: link {link!r} is not a body of this robot (bodies 0..{full.n_bodies - 1})")
            arr = obj.target_positions if isinstance(obj, IKObjectivePosition) else obj.target_rotations
            if hasattr(arr, "device") and str(arr.device) != str(model.device):  # a launch would read another device's pointer
                raise ValueError(f"{what} on link {full.body_names[int(link)]!r}: its targets are on {arr.device}, the model on "
                                 f"{model.device}; create them on the model's device (wp.array(..., device=model.device))")
            t = host(arr).astype(np.float64)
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
        elif isinstance(obj, BranchObjective):
            for name, v in obj.bind(model).values.items():
                if v.ref is not None and not np.all(np.isfinite(v.ref.numpy())):
                    raise ValueError(f"{what}: parameter {name!r} has non-finite values")
        else:
            try:
                as_branch_objective(obj, model)
            except TypeError as exc:
                raise TypeError(f"{what}: {exc}") from None


def make_objectives(model, links, positions, rotations=None, *, offsets=None, rotation_offsets=None, position_weight: float = 1.0,
                    rotation_weight: float = 1.0, limit_weight: float | None = 10.0, posture_weights=None, rest_pose=None):
    """Newton objectives for ``n`` problems on end-effectors ``links`` (names or body indices), for any
    ``IKSolver`` or optimizer: per link an ``IKObjectivePosition`` (and an ``IKObjectiveRotation`` with
    rotations), then the joint limits, then the posture.

    Args:
        positions: Target positions [m], ``(n, E, 3)``; rotations: quaternions ``(x, y, z, w)``, ``(n, E, 4)``, or ``None``.
        offsets: Body-frame points ``(E, 3)`` [m]; rotation_offsets: body-frame rotations ``(E, 4)``.
        limit_weight: Weight of an ``IKObjectiveJointLimit`` on the model's limits, or ``None``.
        posture_weights: Per-dof weights ``[joint_dof_count]`` of an ``IKObjectivePosture`` appended last, or
            ``None``; rest_pose: its rest ``joint_q`` ``[joint_coord_count]`` (default ``model.joint_q``).

    Raises:
        ValueError: For an unknown link, wrong shapes or non-finite targets (naming the link), a
            ``rest_pose`` without ``posture_weights``, or posture arrays that do not fit the model.
    """
    full = br.Articulation.from_newton(model)
    links = [links] if isinstance(links, (str, int)) else list(links)
    bodies = link_bodies(full, links)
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
    if posture_weights is not None:
        posture = IKObjectivePosture(model.joint_q if rest_pose is None else rest_pose, posture_weights)
        posture.validate(model)
        objectives.append(posture)
    elif rest_pose is not None:
        raise ValueError("make_objectives: rest_pose needs posture_weights (the posture objective's per-dof weights)")
    return objectives
