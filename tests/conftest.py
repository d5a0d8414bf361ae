"""Shared fixtures: the shipped robots (loaded once), Newton's own kinematics, and the seeded ``rng``."""

from __future__ import annotations

import functools
import os
import secrets
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
import warp as wp
from hypothesis import settings

from bench.common import load_script  # noqa: F401 - the tests' import of examples/ (no package)

# The tests check numbers, not speed: on the CPU, compile Warp's modules without optimization (a cold
# plan-specialised G1 kernel takes ~10 s at -O0 against ~45 s at -O2). The level is global, CUDA modules
# included, where level 0 builds other kernels than users run (NVRTC's fast-compile mode: 93-152 kB stack
# frames per thread for the G1/H1 plan-specialised kernels, 25-41 GB of device memory reserved per
# process): so a GPU run (NEWTON_BRANCH_TEST_DEVICE=cuda) keeps Warp's default levels.
# NEWTON_BRANCH_TEST_OPT=N sets level N either way.
_LEVEL = os.environ.get("NEWTON_BRANCH_TEST_OPT", "0" if os.environ.get("NEWTON_BRANCH_TEST_DEVICE", "cpu") == "cpu" else "")
wp.config.optimization_level = int(_LEVEL) if _LEVEL else None

# The library quiets Warp's module-load lines the first time it is imported (runtime/warp_log.py); the tests
# keep them (at Warp's default level), since the GPU run's summary reads them from its log
# (bench/summarize_tests.py). Decided here, before any test imports the library.
from newton_branch.runtime import warp_log  # noqa: E402

warp_log.set_verbose(True)

# No test reads the user's tuning cache: "auto" configurations come from the shipped cost model unless a
# test hands a cache of its own (tuning/cache.py's NEWTON_BRANCH_TUNING).
os.environ["NEWTON_BRANCH_TUNING"] = os.path.join(tempfile.mkdtemp(prefix="nb-tuning-"), "tuning.json")

# The tests check the configuration they ask for: every solver compiles it at construction (compile="background"
# served as "wait", runtime/background.py); the tests of the background compile unset this.
os.environ.setdefault("NEWTON_BRANCH_COMPILE", "wait")

# Every random draw is seeded: one seed per run (NEWTON_BRANCH_TEST_SEED, else drawn and printed in the
# report header), from which each test's ``rng`` is derived by its node id, so one failing test replays
# alone with the run's seed. Hypothesis: the "ci" profile (NEWTON_BRANCH_HYPOTHESIS=ci, set by .ci/run and
# the GPU run) is derandomized, so a run's examples, and the modules they compile, are known in advance.
SEED = int(os.environ.get("NEWTON_BRANCH_TEST_SEED") or secrets.randbelow(2**31))
settings.register_profile("ci", derandomize=True, database=None, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None, print_blob=True)
HYPOTHESIS_PROFILE = os.environ.get("NEWTON_BRANCH_HYPOTHESIS", "dev")
settings.load_profile(HYPOTHESIS_PROFILE)
_SEED_KEY = pytest.StashKey[int]()


def seed_of(nodeid: str) -> int:
    """The seed of one test's draws: the run's seed and the test's node id."""
    return zlib.crc32(f"{SEED}:{nodeid}".encode())


def pytest_report_header(config):
    return [f"random draws: NEWTON_BRANCH_TEST_SEED={SEED} (set it to replay this run's draws)",
            f"hypothesis profile: {HYPOTHESIS_PROFILE} (NEWTON_BRANCH_HYPOTHESIS=ci: derandomized)"]


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: robot sweeps, scene regressions and IK gates (the fast tier: -m 'not slow')")
    config.addinivalue_line("markers", "xdist_group(name): pytest-xdist runs the group in one worker (--dist loadgroup)")
    config.addinivalue_line("markers", "device: runs on NEWTON_BRANCH_TEST_DEVICE (set by the collection: the module reads "
                                       "conftest's DEVICE or loads robots with loaded()/robot()); the GPU run selects -m device")


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = getattr(item, "module", None)
        if module is not None and honours_device(module):
            item.add_marker(pytest.mark.device)


def honours_device(module) -> bool:
    """Whether a test module runs on the test device: its ``DEVICE`` is the test device (this file's, or
    its own reading of ``NEWTON_BRANCH_TEST_DEVICE``), or it loads robots with ``loaded`` / ``robot``
    (which load them on that device)."""
    return getattr(module, "DEVICE", None) == DEVICE or any(getattr(module, name, None) is fn for name, fn in (("loaded", loaded), ("robot", robot)))


@pytest.fixture
def rng(request):
    """A ``numpy.random.Generator`` seeded from the run's seed and this test (printed on failure)."""
    seed = seed_of(request.node.nodeid)
    request.node.stash[_SEED_KEY] = seed
    return np.random.default_rng(seed)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if report.failed:
        drawn = item.stash.get(_SEED_KEY, None)
        line = f"replay: NEWTON_BRANCH_TEST_SEED={SEED} python -m pytest '{item.nodeid}'"
        if drawn is not None:
            line += f" (its rng: numpy.random.default_rng({drawn}))"
        report.sections.append(("random seed", line))


ROOT = Path(__file__).resolve().parents[1]


DEVICE = os.environ.get("NEWTON_BRANCH_TEST_DEVICE", "cpu")
# Warp launches by default without checking that array arguments live on the launch device (RELAXED):
# a CPU array handed to a CUDA kernel is an illegal memory access (CUDA error 700) that poisons the
# process. The tests refuse such a launch with an error naming the argument.
wp.config.launch_array_access_mode = wp.config.LaunchArrayAccessMode.STRICT
PAPER_ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")  # the paper's seven (newton_branch.assets)


@functools.cache
def loaded(name: str, floating: bool | None = None):
    """The ``LoadedRobot`` (Newton model + articulation) of a shipped robot (``newton_branch.assets``), with
    the robot table's free root unless ``floating`` says otherwise, on the device the tests solve on
    (``NEWTON_BRANCH_TEST_DEVICE``, default the CPU: the GPU machine's kit has no CPU compiler for
    Newton's CPU kernels). Loaded once per session."""
    from newton_branch.apps.robots import load_robot

    return load_robot(name, floating=floating, device=DEVICE)


def robot(name: str, floating: bool | None = None):
    """The ``br.Articulation`` of a shipped robot (see ``loaded``)."""
    return loaded(name, floating).articulation


@pytest.fixture(scope="session")
def g1():
    return robot("g1")


def frames_problem(problems: int, superblocks: int = 4, width: int = 3):
    """A trajectory's linear problem as ``TrajectoryIKBranch`` states it: free frame blocks, ``br.quadratic`` on
    each diagonal superblock and ``br.coupling`` between neighbours (host arrays: never solved)."""
    import newton_branch as br

    o = br.blocks(width, instances=problems, frames=superblocks, name="frames")
    prob = br.Problem()
    prob.add(br.quadratic(o, np.zeros((problems, superblocks, width, width), np.float32)), name="diagonal")
    prob.add(br.coupling(o[:, 1:], o[:, :-1], np.zeros((problems, superblocks - 1, width, width), np.float32)), name="neighbours")
    return prob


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


def assert_gate_against_native(model, links, pos, rot, q_ours, costs_ours, q_native, costs_native, *, chance_misses=1):
    """The matched-accuracy gate of one draw of IK problems, ours against native from the same starts.

    Both LM iterations are correct, but they part after a rejected step (Newton 1.8's ``IKOptimizerLM``
    shares ``body_q`` between the current and the proposed FK, so after a rejection it linearizes at the
    rejected proposal's poses; we at the current ones) and by float32 rounding, and a few problems in a
    thousand then settle in another local minimum for one solver (the H1 in CI: ours at 1.2 mm, native
    converged, after native's stale Jacobian happened to help). A draw of a few problems would therefore
    fail the gate by chance about as often as a problem is missed. So: ours solves every problem native
    solves (``ik_metrics``' success: 1 mm, 0.01 rad) but at most ``chance_misses``, and the gate holds on
    the problems both solve. A systematic loss fails the count; a chance failure needs
    ``chance_misses + 1`` misses in one draw. ``chance_misses=None``: the gate on every problem (a
    deterministic case, or targets that are not reached exactly). ``pos``/``rot``: ``(n, E, 3|4)`` targets (``rot`` may be
    None); ``q_*``: ``(n, n_coords)`` solutions; ``costs_*``: ``(n,)`` final or best costs."""
    from newton_branch.adapters import ik

    def metrics(q, rows=slice(None)):
        return ik.ik_metrics(model, np.asarray(q)[rows], links, pos[rows], None if rot is None else rot[rows])

    m_ours, m_native = metrics(q_ours), metrics(q_native)
    per_problem = ik.compare_problems(m_ours, m_native, costs_ours, costs_native)
    if chance_misses is None:
        passed, why = ik.matched_accuracy(m_ours, m_native, float(np.sum(costs_ours)), float(np.sum(costs_native)))
        assert passed, f"{why}; {ik.describe_problems(per_problem)}"
        return
    missed = m_native["success"] & ~m_ours["success"]
    assert missed.sum() <= chance_misses, (
        f"ours misses problems {np.flatnonzero(missed).tolist()} that native solves ({m_ours['success_rate']:.0%} against "
        f"{m_native['success_rate']:.0%}); {ik.describe_problems(per_problem)}")
    both = m_ours["success"] & m_native["success"]
    assert both.any(), f"neither solver solved any of the {len(both)} problems"
    m_ours, m_native = metrics(q_ours, both), metrics(q_native, both)
    passed, why = ik.matched_accuracy(m_ours, m_native, float(np.sum(np.asarray(costs_ours)[both])),
                                      float(np.sum(np.asarray(costs_native)[both])))
    assert passed, f"on the {both.sum()} problems both solve: {why}; {ik.describe_problems(per_problem)}"
