"""The pytorch_kinematics baseline of ``bench/ik.py --with-pk``: ``PseudoInverseIK`` from the same starts.

Applies where the problem is one end-effector of a fixed-root serial chain (``pk_applicable``); the
row's settings are ``bench/ik.py``'s ``PK_SETTINGS``.
"""

from __future__ import annotations

import contextlib
import io
import statistics
import time
from pathlib import Path

import numpy as np

VERSION = "0.10.0"
TOLERANCE = 1e-6  # pk freezes a start once it is inside its tolerance; below any gate allowance
# pk's default regularization (1e-9 on J J^T) is below float32 resolution: a start that converges onto a
# singular configuration (UR10 targets near its wrist singularity) makes torch.linalg.solve raise.
REGULARIZATION = 1e-5


def pk_available() -> tuple[bool, str]:
    """``(importable, why)`` of torch and pytorch_kinematics."""
    try:
        import pytorch_kinematics  # noqa: F401
        import torch  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means: skip
        return False, f"pytorch_kinematics not importable: {type(exc).__name__}: {exc}"
    return True, "imported"


def pk_applicable(floating: bool, links) -> tuple[bool, str]:
    """``(applies, why)``: a fixed root and one end-effector ``links``."""
    if floating:
        return False, "free root: pytorch_kinematics chains have no floating-base joint"
    if len(links) != 1:
        return False, f"{len(links)} end-effectors: PseudoInverseIK solves one end-effector of a serial chain"
    return True, "fixed root, one end-effector"


class PKSolver:
    """pytorch_kinematics' ``PseudoInverseIK`` on the serial chain root -> ``link``, from given starts.

    Settings: 24 iterations with early stopping off (the matched iteration budget), its default damped
    least squares (``lm_damping=0.1``, ``lr=1``, no line search; ``regularlization`` 1e-5, see
    ``REGULARIZATION``), joint limits
    by clamping after every step (``clamp_to_limits=True``; its post-solve limit refinement, 10 more
    iterations, off), tolerances 1e-6 m / 1e-6 rad (its sticky convergence would otherwise freeze a
    start at its first iterate inside 1 mm / 0.01 rad). Best start per problem by its own squared error
    (position^2 + rotation^2: the matched cost, whose limit term is zero after clamping)."""

    def __init__(self, urdf: str, link: str, model, robot, starts: np.ndarray, positions, rotations, device: str,
                 iterations: int, regularization: float = REGULARIZATION):
        import pytorch_kinematics as pk
        import torch

        from newton_branch.adapters import ik

        self.torch = torch
        self.device = device
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            chain = pk.build_serial_chain_from_urdf(Path(urdf).read_bytes(), link)
        self.chain = chain.to(dtype=torch.float32, device=device)
        names = self.chain.get_joint_parameter_names(exclude_fixed=True)
        short = {n.rsplit("/", 1)[-1]: b for b, n in enumerate(robot.joint_names)}
        coord = ik.dof_coordinates(model)
        missing = [n for n in names if n not in short]
        if missing:
            raise ValueError(f"pytorch_kinematics joints {missing} not in the Newton model")
        self.coords = np.array([coord[robot.dof_start[short[n]]] for n in names], np.int64)
        B, M, _ = starts.shape
        self.B, self.M = B, M
        retry = torch.tensor(starts[:, :, self.coords], dtype=torch.float32, device=device)
        # The constructor validates (M, DOF) starts shared by every problem; solve() also takes per-problem
        # starts (N, M, DOF) in initial_config, which is how each problem gets its own 17.
        self.ik = pk.PseudoInverseIK(self.chain, retry_configs=retry[0], max_iterations=iterations, pos_tolerance=TOLERANCE,
                                     rot_tolerance=TOLERANCE, early_stopping_any_converged=False, regularlization=regularization,
                                     early_stopping_no_improvement=None, enforce_joint_limits=False, clamp_to_limits=True)
        self.ik.initial_config = retry
        pos = torch.tensor(np.asarray(positions)[:, 0], dtype=torch.float32, device=device)
        xyzw = np.asarray(rotations)[:, 0]
        wxyz = torch.tensor(xyzw[:, [3, 0, 1, 2]], dtype=torch.float32, device=device)
        self.target = pk.Transform3d(pos=pos, rot=wxyz, device=device, dtype=torch.float32)
        self.rows = torch.arange(B, device=device)

    def solve(self):
        sol = self.ik.solve(self.target)
        err = sol.err_pos**2 + sol.err_rot**2
        best = err.argmin(dim=1)
        return sol.solutions[self.rows, best], err[self.rows, best]

    def sync(self):
        if str(self.device).startswith("cuda"):
            self.torch.cuda.synchronize()


def pk_row(cell: dict, args, starts: np.ndarray, iterations: int) -> tuple[dict, dict]:
    """The ``pk`` row of a cell of ``bench/ik.py`` (timed eagerly, ``args.warm`` + ``args.timed`` solves) and its
    ``ik_metrics``; ``starts`` ``(B, starts, n_coords)`` are the native row's."""
    model, robot = cell["model"], cell["robot"]
    device = "cuda" if cell["is_cuda"] else "cpu"
    row = {"solver": "pk", "config": "pk", "B": cell["B"], "regularization": args.pk_regularization, "timing": "eager (torch.cuda.synchronize)" if device == "cuda" else "eager"}
    t0 = time.perf_counter()
    solver = PKSolver(cell["urdf"], cell["link_names"][0], model, robot, starts, cell["positions"], cell["rotations"], device,
                      iterations, regularization=args.pk_regularization)
    solver.sync()
    row["compile_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    q, _ = solver.solve()
    solver.sync()
    row["first_call_s"] = time.perf_counter() - t0
    row["compile_state"] = "none (eager torch)"
    full = np.array(cell["q_nominal"], np.float32, copy=True)
    full[:, solver.coords] = q.detach().cpu().numpy()
    times = []
    for k in range(args.warm + args.timed):
        solver.sync()
        t = time.perf_counter()
        solver.solve()
        solver.sync()
        if k >= args.warm:
            times.append((time.perf_counter() - t) * 1e3)
    row.update(ms=statistics.median(times), ms_min=min(times), ms_max=max(times), replays=len(times), dofs=len(solver.coords))
    from newton_branch.adapters import ik

    metrics = ik.ik_metrics(model, full, cell["links"], cell["positions"], cell["rotations"])
    del solver
    return row, metrics
