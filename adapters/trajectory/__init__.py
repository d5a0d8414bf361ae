"""Trajectory IK (paper Sec. IV-b): ``TrajectoryIKDense`` (the native reference: block-Thomas Cholesky
on Warp tiles), ``TrajectoryIKBranch`` (its factor-and-substitute generated on the frames plan), the objectives Newton 1.8 lacks (``IKObjectiveSmoothness``,
``IKObjectiveJointReference``), and the kernels that assemble the block-tridiagonal superblocks.

* ``branch``: ``TrajectoryIKBranch``, its configurations (``candidates``, ``parse_configuration``, ``choose_configuration``);
* ``dense``: ``TrajectoryIKDense``, frame layout and target checks;
* ``objectives``: ``IKObjectiveSmoothness``, ``IKObjectiveJointReference``, ``scalar_dof_coordinates``;
* ``gate``: the linear-solve gate against a float64 block-Thomas solve (``linear_solve_gate``, ``of_solver``);
* ``kernels``: temporal residuals, assembly, reductions, the block-Thomas kernel.
"""

from . import gate  # noqa: F401
from .branch import (  # noqa: F401
    TIMES,
    TrajectoryIKBranch,
    auto_configuration,
    candidates,
    choose_configuration,
    configuration_name,
    parse_configuration,
)
from .dense import DEFAULT_ITERATIONS, TrajectoryIKDense, frame_layout  # noqa: F401
from .objectives import IKObjectiveJointReference, IKObjectiveSmoothness, scalar_dof_coordinates  # noqa: F401
