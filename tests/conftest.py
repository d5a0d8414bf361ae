"""Shared fixtures: the shipped robots (loaded once), Newton's own kinematics, and the seeded ``rng``."""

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
DEVICE = os.environ.get("NEWTON_BRANCH_TEST_DEVICE", "cpu")
PAPER_ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")  # the paper's seven (newton_branch.assets)


@functools.lru_cache(maxsize=None)
def loaded(name: str, floating: bool | None = None):
    """The ``LoadedRobot`` (Newton model + articulation) of a shipped robot (``newton_branch.assets``), with
    the robot table's free root unless ``floating`` says otherwise, on the device the tests solve on
    (``NEWTON_BRANCH_TEST_DEVICE``, default the CPU: the GPU machine's kit has no CPU compiler for
    Newton's CPU kernels). Loaded once per session."""
    from newton_branch.adapters.robots import load_robot

    return load_robot(name, floating=floating, device=DEVICE)


def robot(name: str, floating: bool | None = None):
    """The ``br.Articulation`` of a shipped robot (see ``loaded``)."""
    return loaded(name, floating).articulation


@pytest.fixture(scope="session")
def g1():
    return robot("g1")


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
