"""PyRoki + jaxls on the waypoint-tracking trajectory task, with the task's residuals in Newton's
conventions (the PyRoki rows of ``bench/trajectory.py --pyroki``; paper Fig. 5 h-n).

The residuals are custom jaxls costs on PyRoki's forward kinematics, term for term those of
``newton_branch.apps.trajectories`` (position, rotation, joint limits, velocity, acceleration, joint
reference; frame 0 a constant), under Newton's LM (lambda 0.1, factor 2, [1e-5, 1e10], step quality >= 1e-3,
no early termination). Linear solvers: ``"cg"`` (block-Jacobi CG at 1e-6, gated), ``"cg_default"`` (jaxls'
inexact default, ungated) and ``"dense"`` (``dense_cholesky``). Fixed-base robots only; URDF ``<mimic>`` tags
are dropped (Newton keeps mimicked joints as dofs). bench/README.md ("pyroki_baseline.py") has every term.

Sources (``bench/pyroki_kit.sh``): PyRoki ``PYROKI_COMMIT`` and jaxls ``JAXLS_COMMIT`` on ``PYTHONPATH``
beside jax (not a dependency of newton-branch).
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass

import numpy as np

PYROKI_COMMIT = "70b30a56b1e1ea83fb4c2cac8fe2c63a0624b9ce"  # chungmin99/pyroki, 2025-06-19
JAXLS_COMMIT = "e19f32539a1416f65257c3e9b0bbd843f469d924"  # brentyi/jaxls, 2025-05-19
LINEAR_SOLVERS = ("cg", "cg_default", "dense")
GATED_CG_TOLERANCE = 1e-6
DENSE_LIMIT_BYTES = 4 << 30  # dense_cholesky forms the whole (residuals x tangents) Jacobian and its normal matrix
FK_TOLERANCE = 1e-4  # [m] PyRoki's forward kinematics against Newton's at the targets' configurations


def missing() -> str | None:
    """Why the PyRoki rows cannot run here (``None`` when jax, jaxls and PyRoki import)."""
    try:
        import jax  # noqa: F401
        import jaxls  # noqa: F401
        import pyroki  # noqa: F401
    except ImportError as exc:
        return f"{exc} (build the sources with bench/pyroki_kit.sh and put them on PYTHONPATH beside jax)"
    return None


@dataclass
class Kinematics:
    """A robot read by PyRoki and tied to Newton's coordinates.

    Attributes:
        robot: The ``pyroki.Robot``.
        newton_coords: ``(A,)`` Newton coordinate of each PyRoki actuated joint.
        links: PyRoki link index of each end-effector.
        lower, upper: ``(A,)`` Newton's limits in PyRoki's order; ``limited`` masks the finite ranges.
    """

    robot: object
    newton_coords: np.ndarray
    links: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    limited: np.ndarray


def load(prep) -> Kinematics:
    """PyRoki's robot for the task's robot file (URDF, fixed base) with the joint and link maps.

    Raises:
        NotImplementedError: For a non-URDF file or a free root.
        ValueError: For a joint or link without a counterpart, or forward kinematics that disagree with
            Newton's by more than ``FK_TOLERANCE`` (naming the link).
    """
    import tempfile
    import xml.etree.ElementTree as ET

    import pyroki as pk
    import yourdfpy
    from loguru import logger

    from newton_branch.adapters.trajectory import scalar_dof_coordinates

    logger.disable("jaxls")  # INFO lines per cost group and on reading the URDF
    logger.disable("pyroki")

    model, path, name = prep.loaded.model, prep.loaded.path, prep.task.robot.name
    if not str(path).endswith(".urdf"):
        raise NotImplementedError(f"PyRoki rows: robot {name!r} is read from {path}; PyRoki reads URDF only")
    coords = scalar_dof_coordinates(model)
    if np.any(coords < 0) or model.joint_coord_count != model.joint_dof_count:
        raise NotImplementedError(f"PyRoki rows: robot {name!r} has a free or multi-coordinate joint; PyRoki rows need a "
                                  "fixed base (e.g. the G1 with --robots g1:fixed)")
    root = ET.parse(path).getroot()
    for joint in root.iter("joint"):
        for mimic in joint.findall("mimic"):
            joint.remove(mimic)
    with tempfile.NamedTemporaryFile("w", suffix=".urdf") as f:
        f.write(ET.tostring(root, encoding="unicode"))
        f.flush()
        urdf = yourdfpy.URDF.load(f.name, load_meshes=False, build_collision_scene_graph=False, load_collision_meshes=False)
    robot = pk.Robot.from_urdf(urdf)
    starts = model.joint_q_start.numpy()
    by_name = {}
    for j, label in enumerate(model.joint_label):
        if starts[j + 1] - starts[j] == 1:
            by_name[re.split(r"/", label)[-1]] = int(starts[j])
    names = list(robot.joints.actuated_names)
    lost = [n for n in names if n not in by_name]
    if lost or len(names) != model.joint_coord_count:
        raise ValueError(f"PyRoki rows: robot {name!r}: PyRoki's actuated joints {names} do not match Newton's coordinates "
                         f"{sorted(by_name, key=by_name.get)} (unmatched: {lost})")
    newton_coords = np.array([by_name[n] for n in names])
    link_names = list(robot.links.names)
    for link in prep.links:
        if link not in link_names:
            raise ValueError(f"PyRoki rows: end-effector link {link!r} is not a PyRoki link of {name!r}")
    links = np.array([link_names.index(link) for link in prep.links], np.int32)
    lo, hi = model.joint_limit_lower.numpy()[newton_coords], model.joint_limit_upper.numpy()[newton_coords]
    kin = Kinematics(robot, newton_coords, links, lo.astype(np.float32), hi.astype(np.float32), (hi - lo) <= 9.9e5)
    check_kinematics(kin, prep)
    return kin


def to_pyroki(kin: Kinematics, q) -> np.ndarray:
    """Newton coordinates ``(..., C)`` in PyRoki's actuated order ``(..., A)``."""
    return np.asarray(q)[..., kin.newton_coords]


def check_kinematics(kin: Kinematics, prep, frames: int = 4) -> None:
    """PyRoki's link positions at the first target configurations against the task's (Newton's) targets."""
    import jax.numpy as jnp

    q = jnp.asarray(to_pyroki(kin, prep.target_q[:frames]))
    poses = np.asarray(kin.robot.forward_kinematics(q))[:, kin.links]  # (F, E, wxyz_xyz)
    err = np.linalg.norm(poses[..., 4:] - prep.positions[:frames], axis=-1)
    if err.max() > FK_TOLERANCE:
        e = int(np.unravel_index(err.argmax(), err.shape)[1])
        raise ValueError(f"PyRoki rows: PyRoki's forward kinematics of link {prep.links[e]!r} is {err.max() * 1e3:.2f} mm from "
                         f"Newton's (tolerance {FK_TOLERANCE * 1e3:.2f} mm): the two read the robot file differently")


def build_problem(kin: Kinematics, prep):
    """The jaxls problem of the task's single trajectory (variables: frames 1 .. T-1) and its start values."""
    import jax.numpy as jnp
    import jaxlie
    import jaxls
    task = prep.task
    if task.problems != 1:
        raise ValueError(f"PyRoki rows: one trajectory per solve (B = 1), got {task.problems}")
    T, dt = task.frames, task.dt
    robot = kin.robot
    Var = robot.joint_var_cls
    q0 = jnp.asarray(to_pyroki(kin, prep.start[0]), jnp.float32)  # frame 0, the nominal pose (clipped)
    ref = q0  # IKObjectiveJointReference's reference: that same nominal pose
    lo, hi, limited = (jnp.asarray(a) for a in (kin.lower, kin.upper, kin.limited))
    E = len(kin.links)
    frames = np.repeat(np.arange(1, T), E)  # cost index -> frame
    ees = np.tile(np.arange(E), T - 1)
    pos = jnp.asarray(prep.positions[frames, ees], jnp.float32)
    wp, wr, wl = task.weight("position"), task.weight("rotation"), task.weight("limit")
    wv, wa, wref = task.weight("velocity"), task.weight("acceleration"), task.weight("reference")
    costs = []

    def pose_residual(vals, var, target_pos, target_wxyz, link):
        pose = robot.forward_kinematics(vals[var])[link]
        res = [wp * (target_pos - pose[4:])]
        if target_wxyz is not None:
            err = jaxlie.SO3(pose[:4]) @ jaxlie.SO3(target_wxyz).inverse()
            res.append(wr * err.log())
        return jnp.concatenate(res)

    if prep.rotations is not None:
        xyzw = prep.rotations[frames, ees]
        wxyz = jnp.asarray(np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1), jnp.float32)
        costs.append(jaxls.Cost(pose_residual, (Var(jnp.asarray(frames - 1)), pos, wxyz, jnp.asarray(kin.links[ees])), name="pose"))
    else:
        costs.append(jaxls.Cost(lambda v, var, p, link: pose_residual(v, var, p, None, link),
                                (Var(jnp.asarray(frames - 1)), pos, jnp.asarray(kin.links[ees])), name="position"))
    ids = jnp.arange(T - 1)
    costs.append(jaxls.Cost(lambda v, var: wl * jnp.where(limited, jnp.maximum(0.0, v[var] - hi) + jnp.maximum(0.0, lo - v[var]), 0.0),
                            (Var(ids),), name="limits"))
    if wref > 0:
        costs.append(jaxls.Cost(lambda v, var: wref * (v[var] - ref), (Var(ids),), name="reference"))
    if wv > 0:
        cv = wv / dt
        costs.append(jaxls.Cost(lambda v, a: cv * (v[a] - q0), (Var(0),), name="velocity (frame 0)"))
        if T > 2:
            costs.append(jaxls.Cost(lambda v, a, b: cv * (v[b] - v[a]), (Var(ids[:-1]), Var(ids[1:])), name="velocity"))
    if wa > 0 and T > 2:
        ca = wa / dt**2
        costs.append(jaxls.Cost(lambda v, b, c: ca * (v[c] - 2.0 * v[b] + q0), (Var(0), Var(1)), name="acceleration (frame 0)"))
        if T > 3:
            costs.append(jaxls.Cost(lambda v, a, b, c: ca * (v[c] - 2.0 * v[b] + v[a]), (Var(ids[:-2]), Var(ids[1:-1]), Var(ids[2:])),
                                    name="acceleration"))
    problem = jaxls.LeastSquaresProblem(costs, [Var(ids)]).analyze()
    start = jaxls.VarValues.make([Var(ids).with_value(jnp.asarray(to_pyroki(kin, prep.start[1:T]), jnp.float32))])
    return problem, Var(ids), start


def solver_options(linear_solver: str, iterations: int) -> dict:
    """``AnalyzedLeastSquaresProblem.solve`` keywords: the LM of the module docstring and the linear solver."""
    import jaxls

    if linear_solver not in LINEAR_SOLVERS:
        raise ValueError(f"PyRoki rows: linear solver {linear_solver!r}; supported: {', '.join(LINEAR_SOLVERS)}")
    linear = {"cg": jaxls.ConjugateGradientConfig(tolerance_min=GATED_CG_TOLERANCE, tolerance_max=GATED_CG_TOLERANCE),
              "cg_default": "conjugate_gradient", "dense": "dense_cholesky"}[linear_solver]
    return {"linear_solver": linear,
            "trust_region": jaxls.TrustRegionConfig(lambda_initial=0.1, lambda_factor=2.0, lambda_min=1e-5, lambda_max=1e10,
                                                    step_quality_min=1e-3),
            "termination": jaxls.TerminationConfig(max_iterations=iterations, early_termination=False),
            "verbose": False, "return_summary": True}


def dense_bytes(problem) -> int:
    """Bytes of the dense Jacobian and normal matrix ``dense_cholesky`` forms (float32)."""
    r, n = problem.jac_coords_coo.shape
    return 4 * (r * n + n * n)


def linear_gate(problem, vals, lambd: float, options: dict) -> dict:
    """The linear-solve gate of one step at ``vals`` (the final iterate) with damping ``lambd``: the
    step jaxls' linear solver takes, against a float64 sparse direct solve of ``(J^T J + lambd I) x =
    -J^T r`` (``scipy``) with jaxls' own float32 right-hand side (as the band gate takes the solver's
    ``b_bar``); ``relative_residual`` and ``step_error`` as ``verify.trajectory``."""
    import importlib

    import jax
    import jax.numpy as jnp
    import jaxls
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    solvers = importlib.import_module(jaxls.ConjugateGradientConfig.__module__)  # jaxls._solvers, or its _py310 copy

    from newton_branch.verify import trajectory as gate

    r, jac_cache = problem.compute_residual_vector(vals, include_jac_cache=True)
    A = problem._compute_jac_values(vals, jac_cache)
    values = jnp.concatenate([block_row.blocks_concat.flatten() for block_row in A.block_rows])
    AT_ = jax.linear_transpose(A.multiply, jnp.zeros((A.shape[1],)))
    ATb = -AT_(r)[0]
    linear = options["linear_solver"]
    if linear == "dense_cholesky":
        Ad = A.to_dense()
        H = Ad.T @ Ad + lambd * jnp.eye(Ad.shape[1])
        x = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(H), ATb)
    else:
        cfg = solvers.ConjugateGradientConfig() if linear == "conjugate_gradient" else linear
        x, _ = cfg._solve(problem, A, lambda v: AT_(A.multiply(v))[0] + lambd * v, ATb=ATb,
                          prev_linear_state=solvers._ConjugateGradientState(ATb_norm_prev=0.0, eta=cfg.tolerance_max))
    coo = problem.jac_coords_coo
    J = sp.coo_matrix((np.asarray(values, np.float64), (np.asarray(coo.rows), np.asarray(coo.cols))), shape=coo.shape).tocsr()
    H = (J.T @ J + lambd * sp.identity(J.shape[1])).tocsc()
    b = -np.asarray(ATb, np.float64)  # the right-hand side jaxls formed (float32): at convergence J^T r cancels to rounding
    x = np.asarray(x, np.float64)
    want = spla.spsolve(H, -b)
    out = gate.verdict((H @ x + b)[None], b[None], x[None], want[None])
    del out["worst_problem"]  # one system
    return {**out, "lambda": float(lambd)}


@dataclass
class PyRokiResult:
    """A PyRoki solve: ``joint_q (T, C)`` in Newton's coordinates, timing and its linear-solve gate."""

    joint_q: np.ndarray
    timing: object
    jit_seconds: float
    iterations: int
    cost_history: list
    linear_gate: dict
    linear_solver: str


def solve(prep, linear_solver: str = "cg", warm: int | None = None, timed: int | None = None,
          kin: Kinematics | None = None) -> PyRokiResult:
    """Solve the task's trajectory with PyRoki + jaxls: one first call (JIT), then ``warm`` and ``timed``
    calls (default: the trajectory protocol's, ``timing.WARM`` and ``trajectories.TIMED``) on a host
    clock around ``block_until_ready`` (``apps.timing.Timing``).

    Raises:
        MemoryError: For ``"dense"`` when the dense Jacobian exceeds ``DENSE_LIMIT_BYTES``.
    """
    import jax

    from newton_branch.apps import timing, trajectories

    warm = timing.WARM if warm is None else warm
    timed = trajectories.TIMED if timed is None else timed
    kin = kin or load(prep)
    problem, var, start = build_problem(kin, prep)
    options = solver_options(linear_solver, prep.task.iterations)
    if linear_solver == "dense" and dense_bytes(problem) > DENSE_LIMIT_BYTES:
        raise MemoryError(f"dense_cholesky needs {dense_bytes(problem) / 2**30:.1f} GiB for the dense Jacobian and normal matrix "
                          f"(limit {DENSE_LIMIT_BYTES / 2**30:.0f} GiB)")

    def run():
        vals, summary = problem.solve(start, **options)
        jax.block_until_ready((vals, summary))
        return vals, summary

    t0 = time.perf_counter()
    vals, summary = run()
    jit = time.perf_counter() - t0
    ms = []
    for i in range(warm + timed):
        t0 = time.perf_counter()
        run()
        if i >= warm:
            ms.append((time.perf_counter() - t0) * 1e3)
    its = int(summary.iterations)
    gate = linear_gate(problem, vals, float(np.asarray(summary.lambda_history)[its - 1]), options)
    q = np.array(prep.start[: prep.task.frames], np.float32)
    q[1:, kin.newton_coords] = np.asarray(vals[var])
    return PyRokiResult(q, timing.Timing(tuple(ms), "host clock around block_until_ready", warm), jit, its,
                        np.asarray(summary.cost_history).tolist(), gate, linear_solver)
