"""Newton's names the contact adapter relies on, imported in one place (Newton is pinned: ``newton==1.8.0``).

Public: ``newton.solvers.SolverSteel``. Private (no API promise; the exact pin keeps them, and
``SolverSteelBranch`` checks at construction that each stage it overrides still exists with the
signature below, refusing to run otherwise):

* ``gather_JY_to_world``: Steel's copy of the size-grouped ``J``/``Y`` rows into the per-world rows;
* ``kernel_overrides``: Steel's construction-time seam that pins its kernel choices (the branch groups
  need the general dense path: no sparse or diagonal mass factor);
* ``normalize_solve_mode``: Steel's map of its 1.8-prerelease ``solve_mode`` / ``articulated_contact_response``
  spellings; ``ConstructionOption``: the descriptor class of Steel's constructor options;
* ``OVERRIDDEN_STAGES``: the private ``SolverSteel`` methods the adapter overrides, with their
  parameters (``self`` first), as in ``newton/_src/solvers/steel/solver_steel.py`` of 1.8.0.
"""

import newton
from newton._src.solvers.steel._testing import current_kernel_overrides, kernel_overrides  # noqa: F401
from newton._src.solvers.steel.kernels import gather_JY_to_world  # noqa: F401
from newton._src.solvers.steel.solver_steel import _ConstructionOption as ConstructionOption  # noqa: F401
from newton._src.solvers.steel.solver_steel import _normalize_solve_mode as normalize_solve_mode  # noqa: F401
from newton.solvers import SolverSteel  # noqa: F401

NEWTON_VERSION = "1.8.0"

# Steel's kernel choices that pin its general dense path (no sparse or diagonal mass factor; on CUDA a
# standing ANYmal or G1 otherwise takes the sparse path, which keeps no world J / Y rows)
DENSE_PATH = {"sparse_mass_matrix": False, "diagonal_mass": False}

OVERRIDDEN_STAGES = {
    "_stage1_crba": ("self", "state_aug"),
    "_stage2_cholesky_loop": ("self", "size"),
    "_stage2_cholesky_tiled": ("self", "size"),
    "_stage3_trisolve_loop": ("self", "size", "state_aug"),
    "_stage3_trisolve_tiled": ("self", "size", "state_aug"),
    "_stage4_hinv_jt_par_row": ("self", "size"),
    "_stage4_hinv_jt_tiled": ("self", "size"),
    "_propagation_setup": ("self", "state_in", "state_aug", "dt"),
    "_propagation_refresh_twists": ("self", "force"),
    "_propagation_propagate_impulses": ("self",),
}

# attributes of a constructed SolverSteel the adapter reads (size groups, row tables, path choices)
READ_ATTRIBUTES = (
    "_size_groups", "_group_to_art", "_n_arts_by_size", "_R_by_size", "_J_by_size", "_Y_by_size", "_articulation_dof_start",
    "_articulation_constraint_max", "_articulation_max_dofs", "_constraint_count", "_art_to_world", "_aug_row_counts",
    "_aug_row_dof_index", "_aug_row_K", "_dynamics_art_active", "_hinv_jt_writes_world", "_hinv_jt_diag_sizes",
    "_articulation_world_dof_offset", "_J_world", "_Y_world", "_jy_world_aliased", "_sparse_mass_matrix_size",
    "_sparse_diagonal_response_size", "_execution_plan", "_paired_response_primary_size", "_local_internal_fast_path",
    "_crba_cholesky_kernels_by_size", "_crba_cholesky_warp_kernels_by_size", "_inverse_cholesky_kernels_by_size",
    "_Linv_by_size", "_drive_mode", "_sparse_diagonal_contact_solve", "_propagation_active", "_propagation_tree_sizes",
    "_propagation_same_articulation_rows", "_propagation_joint_split", "_propagation_body_com_rel", "_propagation_body_response",
    "_propagation_body_response_split", "_propagation_body_impulses", "_body_to_joint", "_v_out", "_propagation_constraint_count",
    "_propagation_body_a", "_propagation_body_b", "_body_to_articulation",
)


def version() -> str:
    return newton.__version__
