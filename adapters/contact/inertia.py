"""The inertia problem of one Steel size group and its generated solver (paper Sec. IV-c, Fig. 2c).

Per instance (articulation) ``H = M(q) + diag(R)``, ``R`` Steel's effective armature (``_R_by_size``) plus the
augmented drive stiffness. The dense plan takes Steel's own joint-space ``M`` (its CRBA's ``_H_by_size``, drive
stiffness included) as one dense block (``br.blocks(s)``, ``br.quadratic``): the factor and solves replaced,
the assembly Steel's. The tree plan needs the body twists (its response blocks and propagation read them), so
there ``M = sum_b A_b^T I_b A_b`` comes from Steel's world-frame spatial inertias ``I_b`` (``state_aug._body_I_s``,
at the articulation origin) and motion subspaces (``state_aug._joint_S_s``) as ``br.quadratic`` on the twists,
``R`` and the drive stiffness (``_aug_row_K``) as ``br.damping`` per dof, and Steel's CRBA skips the group.

``InertiaGroup.refresh`` gathers those arrays into the group's instance layout (one launch; the maps are
``groups.SizeGroup``'s), ``factor`` factors, and the solves are ``Solver.solve`` with ``br.DofRows`` on Steel's
own row tables: ``Y = H^-1 J^T`` from ``_J_by_size`` into ``_Y_by_size`` (columns = the world's row count),
``qdd = H^-1 tau`` through a one-row table.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import warp as wp

import newton_branch as br
from newton_branch.tuning.configs import Configuration

from .groups import SizeGroup

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _gather_group(
    body_map: wp.array2d(dtype=wp.int32),
    dof_map: wp.array2d(dtype=wp.int32),
    group_to_art: wp.array(dtype=wp.int32),
    articulation_dof_start: wp.array(dtype=wp.int32),
    max_dofs: int,
    row_counts: wp.array(dtype=wp.int32),
    row_dof_index: wp.array(dtype=wp.int32),
    row_K: wp.array(dtype=wp.float32),
    armature: wp.array2d(dtype=wp.float32),
    body_I_s: wp.array(dtype=wp.spatial_matrix),
    joint_S_s: wp.array(dtype=wp.spatial_vector),
    drives: int,
    inertia: wp.array2d(dtype=wp.spatial_matrix),
    subspace: wp.array2d(dtype=wp.spatial_vector),
    diagonal: wp.array2d(dtype=wp.float32),
):
    """One thread per (instance, slot): body inertias, dof subspaces and the diagonal ``R + K`` (Steel's
    ``apply_augmented_mass_diagonal_grouped`` rule: the rows of the articulation's augmented drives with
    ``K > 0`` on its dofs)."""
    i, k = wp.tid()
    art = group_to_art[i]
    if k < body_map.shape[1]:
        inertia[i, k] = body_I_s[body_map[i, k]]
    if k < dof_map.shape[1]:
        subspace[i, k] = joint_S_s[dof_map[i, k]]
        d = armature[i, k]
        if drives != 0:
            dof = articulation_dof_start[art] + k
            for r in range(row_counts[art]):
                row = art * max_dofs + r
                if row_dof_index[row] == dof and row_K[row] > 0.0:
                    d += row_K[row]
        diagonal[i, k] = d


@wp.kernel
def _gather_mass(H: wp.array3d(dtype=wp.float32), R: wp.array2d(dtype=wp.float32), out: wp.array4d(dtype=wp.float32)):
    """``dim = (n, s, s)``: ``out[i, 0] = H[i] + diag(R[i])`` (Steel's CRBA ``H_by_size`` and armature)."""
    i, r, c = wp.tid()
    v = H[i, r, c]
    if r == c:
        v += R[i, r]
    out[i, 0, r, c] = v


@wp.kernel
def _world_row_counts(group_to_art: wp.array(dtype=wp.int32), art_to_world: wp.array(dtype=wp.int32),
                      constraint_count: wp.array(dtype=wp.int32), active_rows: wp.array(dtype=wp.int32)):
    """Each instance's active ``Y`` columns: its world's row count (rows are built after the factor)."""
    i = wp.tid()
    active_rows[i] = constraint_count[art_to_world[group_to_art[i]]]


@wp.kernel
def _gather_dofs(dof_map: wp.array2d(dtype=wp.int32), src: wp.array(dtype=wp.float32), out: wp.array3d(dtype=wp.float32)):
    """``out[i, 0, d] = src[dof_map[i, d]]``: a global dof vector as one row per instance."""
    i, d = wp.tid()
    out[i, 0, d] = src[dof_map[i, d]]


@wp.kernel
def _scatter_dofs(dof_map: wp.array2d(dtype=wp.int32), group_to_art: wp.array(dtype=wp.int32), active: wp.array(dtype=wp.int32),
                  rows: wp.array3d(dtype=wp.float32), dst: wp.array(dtype=wp.float32)):
    """``dst[dof_map[i, d]] = rows[i, 0, d]`` for the articulations whose dynamics are active."""
    i, d = wp.tid()
    if active[group_to_art[i]] != 0:
        dst[dof_map[i, d]] = rows[i, 0, d]


def _dof_stride(dof_map: np.ndarray) -> tuple[int, int] | None:
    """``(first, stride)`` where instance ``i``'s dofs are ``first + i * stride + 0 .. s - 1`` (``dof_map``: ``(n, s)``;
    e.g. one robot per world, the worlds alike), else ``None``."""
    n, s = dof_map.shape
    first = int(dof_map[0, 0])
    stride = int(dof_map[1, 0]) - first if n > 1 else s
    want = first + stride * np.arange(n)[:, None] + np.arange(s)[None, :]
    return (first, stride) if stride >= s and np.array_equal(dof_map, want) else None


class InertiaGroup:
    """The generated solver of one size group's inertia problem.

    Args:
        group: The group's ``SizeGroup`` (instances, topology, index maps).
        config: ``Configuration`` (order ``"dense"`` or ``"tree"``, schedule, specialise, block size), or
            ``choose(problem, instances) -> (Configuration, info)`` for ``"auto"`` (``tuning.contact.choose_configuration``).
        max_rows: Steel's ``articulation_constraint_max`` (``K``: columns per ``Y`` solve).
        device: The model's device; response_columns: columns per sweep for the response blocks (if > max_rows);
            worlds: Steel's world of each instance (host ``(n,)``; ``None``: not known).

    Attributes:
        config: The configuration that runs; choice: how it was chosen (``source``, ``why``, ...).
        steel_mass: Whether the problem is Steel's CRBA ``H`` (the dense plan) rather than the body inertias.
        coordinates: What the solves run on: the dense block ``q`` or the tangents ``u`` (then ``x``: the twists).
    """

    def __init__(self, group: SizeGroup, config: Configuration | Callable, max_rows: int, device, response_columns: int = 0,
                 worlds: np.ndarray | None = None):
        self.group, self.device = group, device
        # instance i alone in world i (one articulation of the group per world, in order): the instances' row counts
        # are Steel's per-world counts themselves (no gather launch)
        self.one_per_world = worlds is not None and np.array_equal(worlds, np.arange(len(group.articulations)))
        self.dof_stride = _dof_stride(group.dof_map)
        n, robot = len(group.articulations), group.robot
        self.n_instances, self.max_rows = n, max_rows
        self.body_map = wp.array(group.body_map, dtype=wp.int32, device=device)
        self.dof_map = wp.array(group.dof_map, dtype=wp.int32, device=device)
        self.group_to_art = wp.array(group.articulations, dtype=wp.int32, device=device)
        self.tau = wp.zeros((n, 1, robot.n_dofs), dtype=wp.float32, device=device)
        self.qdd = wp.zeros((n, 1, robot.n_dofs), dtype=wp.float32, device=device)
        self.active_rows = wp.zeros(n, dtype=wp.int32, device=device)
        self.u = self.x = None  # the tangents and twists of the body-inertia problem (tree plan, or "auto"'s choice)
        if isinstance(config, Configuration):
            self.config, self.choice = config, {"source": "given", "configuration": config.name, "why": "order and schedule given"}
        else:  # "auto": the choice reads the structure of the body-inertia problem (the tuning cache's key)
            self.config, self.choice = config(self._body_problem(n, robot, device), n)
        config = self.config
        self.steel_mass = config.order == "dense"
        if self.steel_mass:
            self.mass = wp.zeros((n, 1, robot.n_dofs, robot.n_dofs), dtype=wp.float32, device=device)
            self.coordinates = q = br.blocks(robot.n_dofs, instances=n, name="q")
            problem = br.Problem()
            problem.add(br.quadratic(q, self.mass), name="mass")
            self.plan = br.plan(problem, br.order.eliminate(q))
        else:
            problem = self._body_problem(n, robot, device)
            self.coordinates = self.u
            self.plan = br.plan(problem, br.order.tree(self.u))
        schedule = getattr(br.Schedule, config.schedule)(self.plan, **config.schedule_options())
        # every Y column in one sweep where the kernels take column tiles (the plan-specialised instance-blocks
        # kernels sweep one column at a time); the tree plan recovers the twists, which its response blocks read
        one_column = config.specialize and config.schedule == "instance_blocks"
        columns = max(max_rows, response_columns)
        self.solver = br.compile(self.plan, schedule, device=device, specialize=config.specialize, columns=columns,
                                 resolve=not self.steel_mass, rhs_tile=1 if one_column else columns)
        self._one_row = wp.zeros((n, 1), dtype=wp.int32, device=device)
        self._row_ids = wp.array(np.tile(np.arange(max_rows, dtype=np.int32), (n, 1)), dtype=wp.int32, device=device)
        self._tau_in = br.DofRows(self.tau, self._one_row, scale=-1.0)
        self._qdd_out = br.DofRows(self.qdd, self._one_row)
        self._rows = {}
        self._dof_views = {}

    def _body_problem(self, n: int, robot, device):
        """``sum_b A_b^T I_b A_b + diag(R + K)`` on the tangents ``u`` and twists ``x`` (built once)."""
        if self.u is None:
            self.inertia = wp.zeros((n, robot.n_bodies), dtype=wp.spatial_matrix, device=device)
            self.subspace = wp.zeros((n, robot.n_dofs), dtype=wp.spatial_vector, device=device)
            self.diagonal = wp.zeros((n, robot.n_dofs), dtype=wp.float32, device=device)
            self.u = br.tangents(robot, instances=n)
            self.x = br.twists(self.u, S=self.subspace)
            self._problem = br.Problem()
            self._problem.add(br.quadratic(self.x, self.inertia))
            self._problem.add(br.damping(self.u, weight=self.diagonal))
        return self._problem

    def refresh(self, steel, state_aug) -> None:
        """Gather this step's ``H`` (dense plan: Steel's CRBA and armature) or inertias, subspaces and
        diagonal (tree plan) from ``steel`` (one launch)."""
        size = self.group.size
        if self.steel_mass:
            wp.launch(_gather_mass, dim=(self.n_instances, size, size), device=self.device,
                      inputs=[steel._H_by_size[size], steel._R_by_size[size]], outputs=[self.mass])
            return
        n_slots = max(self.group.robot.n_bodies, self.group.robot.n_dofs)
        wp.launch(_gather_group, dim=(self.n_instances, n_slots), device=self.device,
                  inputs=[self.body_map, self.dof_map, self.group_to_art, steel._articulation_dof_start, steel._articulation_max_dofs,
                          steel._aug_row_counts, steel._aug_row_dof_index, steel._aug_row_K, steel._R_by_size[size], state_aug._body_I_s,
                          state_aug._joint_S_s, int(steel._drive_mode == "augmented")],
                  outputs=[self.inertia, self.subspace, self.diagonal])

    def factor(self) -> None:
        self.solver.factor()

    def solve_accelerations(self, tau, qdd, dynamics_active) -> None:
        """``qdd = H^-1 tau`` on the group's dofs of Steel's global ``tau``/``qdd`` (``joint_dof_count``,), for the
        articulations whose dynamics are active (``dynamics_active``: Steel's per-articulation mask, which only its
        sleeping writes, and every group stays native under sleeping). Where the group's dofs lie at one stride per
        instance (``dof_stride``) the solve reads and writes Steel's arrays in place through strided views."""
        if self.dof_stride is not None and tau.is_contiguous and qdd.is_contiguous:
            rhs, out = self._dof_view(tau, -1.0), self._dof_view(qdd, 1.0)
            self.solver.solve(rhs=rhs, on=self.coordinates, dofs=out)
            return
        wp.launch(_gather_dofs, dim=self.dof_map.shape, device=self.device, inputs=[self.dof_map, tau, self.tau])
        self.solver.solve(rhs=self._tau_in, on=self.coordinates, dofs=self._qdd_out)
        wp.launch(_scatter_dofs, dim=self.dof_map.shape, device=self.device,
                  inputs=[self.dof_map, self.group_to_art, dynamics_active, self.qdd, qdd])

    def _dof_view(self, a, scale: float):
        """``br.DofRows`` on a ``(n, 1, s)`` strided view of the global dof array ``a`` (kept per pointer)."""
        key = (a.ptr, scale)
        if key not in self._dof_views:
            first, stride = self.dof_stride
            n, s = self.dof_map.shape
            view = wp.array(ptr=a.ptr + 4 * first, dtype=wp.float32, shape=(n, 1, s), strides=(4 * stride, 4 * s, 4), device=a.device)
            self._dof_views[key] = (br.DofRows(view, self._one_row, scale=scale), a)  # a: keeps the memory alive
        return self._dof_views[key][0]

    def solve_responses(self, J, Y, constraint_count, art_to_world) -> None:
        """``Y[i, c] = H_i^-1 J[i, c]^T`` for the rows ``c`` below the instance's world row count
        (``J``, ``Y``: Steel's ``(n_s, K, s)`` size-group tables; other rows are left as they are;
        ``constraint_count``: Steel's rows per world, ``art_to_world`` its articulation -> world)."""
        active = constraint_count
        if not self.one_per_world or constraint_count.shape != (self.n_instances,):
            wp.launch(_world_row_counts, dim=self.n_instances, device=self.device,
                      inputs=[self.group_to_art, art_to_world, constraint_count], outputs=[self.active_rows])
            active = self.active_rows
        key = (J.ptr, Y.ptr)
        if key not in self._rows:  # Steel's double buffer alternates two tables
            self._rows[key] = (br.DofRows(J, self._row_ids, scale=-1.0), br.DofRows(Y, self._row_ids))
        rhs, out = self._rows[key]
        self.solver.solve(rhs=rhs, on=self.coordinates, dofs=out, active_columns=active)

    def report(self) -> dict:
        return {"size": self.group.size, "instances": self.n_instances, "bodies": self.group.robot.n_bodies,
                "inertia": "steel_crba" if self.steel_mass else "body_inertias", "configuration": self.config.name, "source": self.choice["source"], "why": self.choice["why"]}
