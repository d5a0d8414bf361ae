"""Shared fixtures: robot files from ../shared/robots and their articulations (loaded once)."""

from __future__ import annotations

import functools
import os
from pathlib import Path

import pytest
import warp as wp

# The tests check numbers, not speed: compile Warp's CPU modules without optimization (a cold
# plan-specialised G1 kernel takes ~10 s at -O0 against ~45 s at -O2). NEWTON_BRANCH_TEST_OPT=2 restores it.
wp.config.optimization_level = int(os.environ.get("NEWTON_BRANCH_TEST_OPT", "0"))

ROOT = Path(__file__).resolve().parents[1]
SHARED_ROBOTS = Path(os.environ.get("NEWTON_BRANCH_ROBOTS", ROOT.parent / "shared" / "robots"))

G1 = SHARED_ROBOTS / "unitree_g1" / "g1_29dof_rev_1_0.urdf"
G1_MJCF = SHARED_ROBOTS / "unitree_g1" / "g1_29dof_rev_1_0.xml"
H1 = SHARED_ROBOTS / "unitree_h1_with_hand" / "h1_with_hand.urdf"

ROBOT_FILES = {
    "ur10": (SHARED_ROBOTS / "ur10" / "ur10.urdf", False),
    "fr3": (SHARED_ROBOTS / "franka_fr3" / "fr3_franka_hand.urdf", False),
    "allegro": (SHARED_ROBOTS / "allegro_hand" / "allegro_hand_description_right.urdf", False),
    "anymal": (SHARED_ROBOTS / "anymal_c" / "anymal.urdf", True),
    "g1": (G1, True),
    "g1_hands": (SHARED_ROBOTS / "unitree_g1" / "g1_29dof_with_hand_rev_1_0.urdf", True),
    "h1": (H1, True),
}


@functools.lru_cache(maxsize=None)
def load(path: str, floating: bool):
    """Newton's model on the device the tests solve on (``NEWTON_BRANCH_TEST_DEVICE``, default the CPU: the
    GPU machine's kit has no CPU compiler for Newton's CPU kernels)."""
    from newton_branch.adapters.robots import load_robot

    return load_robot(path, floating=floating, device=os.environ.get("NEWTON_BRANCH_TEST_DEVICE", "cpu"))


def loaded_or_skip(path: Path, floating: bool):
    """The ``LoadedRobot`` (Newton model + articulation) of a robot file, or skip the test without it."""
    if not path.is_file():
        pytest.skip(f"robot file {path} not present (../shared/robots)")
    return load(str(path), floating)


def robot_or_skip(path: Path, floating: bool):
    return loaded_or_skip(path, floating).articulation


@pytest.fixture(scope="session")
def g1():
    return robot_or_skip(G1, True)


def newton_kinematics(model, q, objectives):
    """Newton's own FK poses, motion subspaces, analytic Jacobian and residuals at joint coordinates ``q``
    (``(B, n_coords)``), through ``IKOptimizerLM`` in analytic mode: the inputs an adapter hands over."""
    import newton.ik as ik
    import warp as wp

    opt = ik.IKOptimizerLM(model, q.shape[0], objectives, jacobian_mode=ik.IKJacobianType.ANALYTIC)
    ctx = opt._ctx_solver(wp.array(q, dtype=wp.float32, device=model.device))
    opt._residuals_analytic(ctx)
    jacobian = opt._jacobian_at(ctx)
    return ctx.fk_body_q, ctx.motion_subspace, jacobian, ctx.residuals
