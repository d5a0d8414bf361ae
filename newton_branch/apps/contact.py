"""Contact scenes (``kind = "contact"``): a robot standing in ``batch`` worlds under Newton's SolverSteel,
behind ``newton-branch run`` and ``regress`` (paper Sec. IV-c).

The keys (docs/scenes.md, "Contact scenes"): ``robot``, ``floating``, ``batch`` worlds, ``boxes``, ``substeps``,
``dt`` [s], ``sink`` [m], a ``"contact"`` ``solver`` of the registry with branch's ``[solver_options]``
(``order``, ``schedule``: ``"auto"`` too; ``schedule_options``, ``specialize``) and ``[steel_options]``
(SolverSteel keywords, the same for both solvers).

``run`` steps ``substeps`` substeps eagerly and writes ``<name>.json`` (time per substep, row counts,
impulse and velocity extremes, which groups branch replaced) and ``<name>.npz`` (``joint_q`` and
``joint_qd`` per substep). ``regress`` steps branch and native side by side from the same state
(native's trajectory) and applies ``verify.contact`` at every substep.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .progress import plural, step

CONTACT_KEYS = ("kind", "name", "robot", "floating", "batch", "boxes", "substeps", "dt", "sink", "solver", "solver_options", "steel_options")
BRANCH_OPTIONS = ("order", "schedule", "schedule_options", "specialize")


@dataclass(frozen=True)
class ContactScene:
    """A validated contact scene (see the module docstring for the keys)."""

    name: str
    robot: str
    source: str | None = None
    floating: bool = True
    batch: int = 2
    boxes: int = 0
    substeps: int = 5
    dt: float = 0.005
    sink: float = 0.005
    solver: str = "branch"
    solver_options: dict = field(default_factory=dict)
    steel_options: dict = field(default_factory=dict)
    kind = "contact"
    frames = None  # not a trajectory scene

    def __post_init__(self):
        from newton_branch import registry

        from .scene_common import SceneError

        where = f"scene {self.source}" if self.source else "arguments"
        for key, minimum in (("batch", 1), ("boxes", 0), ("substeps", 1)):
            value = getattr(self, key)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise SceneError(f"{where}: {key} must be an integer >= {minimum}, got {value!r}")
        for key in ("dt", "sink"):
            value = getattr(self, key)
            if not math.isfinite(value) or value < 0 or (key == "dt" and value == 0):
                raise SceneError(f"{where}: {key} must be a finite number {'> 0' if key == 'dt' else '>= 0'}, got {value!r}")
        names = registry.available("contact")
        if self.solver not in names:
            raise SceneError(f"{where}: solver {self.solver!r} is not a contact solver; available: {', '.join(names)}")
        allowed = BRANCH_OPTIONS if self.solver == "branch" else ()
        unknown = [k for k in self.solver_options if k not in allowed]
        if unknown:
            raise SceneError(f"{where}: solver_options.{unknown[0]} is not an option of contact solver {self.solver!r}"
                             + (f" (it takes {', '.join(allowed)})" if allowed else " (it takes none)"))
        from newton_branch.adapters.contact.steel import DEFAULT_ORDER, DEFAULT_SCHEDULE, STEEL_KEYWORDS
        from newton_branch.tuning.configs import AUTO, Configuration
        from newton_branch.tuning.contact import rule

        o = self.solver_options
        if self.solver == "branch":
            order, schedule = o.get("order", DEFAULT_ORDER), o.get("schedule", DEFAULT_SCHEDULE)
            block_dim = (o.get("schedule_options") or {}).get("block_dim")
            try:  # what is fixed is a configuration; "auto" is the solver's to resolve (rule: its fallback)
                if AUTO in (order, schedule):
                    rule(order, schedule, o.get("specialize", False), block_dim)
                else:
                    Configuration(order, schedule, bool(o.get("specialize", False)), block_dim)
            except ValueError as exc:
                raise SceneError(f"{where}: solver_options: {exc}") from None

        unknown = [k for k in self.steel_options if k not in STEEL_KEYWORDS]
        if unknown:
            raise SceneError(f"{where}: steel_options.{unknown[0]} is not a SolverSteel keyword")

    def replace(self, **changes) -> ContactScene:
        return dataclasses.replace(self, **changes)

    def options(self, solver: str) -> dict:
        """Keywords of ``solver`` (``"branch"`` or ``"native"``) for this scene: Steel's, plus branch's own."""
        own = self.solver_options if solver == "branch" and self.solver == "branch" else {}
        return {**self.steel_options, **own}


def load(data: dict, path: Path) -> ContactScene:
    """The ``ContactScene`` of a parsed TOML table (``scene_files.load_scene`` hands ``kind = "contact"`` here)."""
    from .scene_common import SceneError, _check_keys, _typed, resolve_robot

    where = f"scene {path}"
    _check_keys(data, CONTACT_KEYS, where)
    robot = _typed(data, "robot", str, where, "")
    if robot is None:
        raise SceneError(f"{where}: robot is required (a shipped robot's name, a robot file or a Newton bundled asset name)")
    source = resolve_robot(robot, path.resolve().parent, where)
    return ContactScene(
        name=_typed(data, "name", str, where, "", path.stem), robot=source.path, source=str(path),
        floating=_typed(data, "floating", bool, where, "", True),
        batch=_typed(data, "batch", int, where, "", 2), boxes=_typed(data, "boxes", int, where, "", 0),
        substeps=_typed(data, "substeps", int, where, "", 5), dt=float(_typed(data, "dt", (int, float), where, "", 0.005)),
        sink=float(_typed(data, "sink", (int, float), where, "", 0.005)), solver=_typed(data, "solver", str, where, "", "branch"),
        solver_options=dict(_typed(data, "solver_options", dict, where, "", {})),
        steel_options=dict(_typed(data, "steel_options", dict, where, "", {})))


def build(scene: ContactScene, device=None):
    """The scene's worlds (``apps.worlds.standing_worlds``)."""
    from newton_branch.apps import worlds

    return worlds.standing_worlds(scene.robot, scene.batch, boxes=scene.boxes, sink=scene.sink, floating=scene.floating,
                                  device=device or "cpu")


def make_solver(scene: ContactScene, worlds_, solver: str):
    from newton_branch import registry

    return registry.get("contact", solver)(worlds_.model, **scene.options(solver))


def _worlds(scene: ContactScene, device, log):
    with step(log, f"{scene.name}: building {plural(scene.batch, 'world')} of {os.path.basename(scene.robot)}"
                   + (f" with {plural(scene.boxes, 'box', 'boxes')} each" if scene.boxes else ""), compiles=True):
        return build(scene, device)


def run(scene: ContactScene, device=None, log=print) -> dict:
    """Step ``scene.substeps`` substeps with the scene's solver; returns the summary (and the trajectory
    under ``"trajectory"``: ``joint_q``, ``joint_qd`` per substep). ``log`` gets a start and an end line for
    each step that can take long (building the worlds and the solver, the first substep: compiles)."""
    import warp as wp

    w = _worlds(scene, device, log)
    with step(log, f"{scene.name}: building the {scene.solver} contact solver", compiles=True) as built:
        solver = make_solver(scene, w, scene.solver)
    construct = built.seconds
    model = w.model
    (s0, s1), control, pipeline, contacts = w.substep_buffers()
    times, q, qd, rows, impulses = [], [], [], [], []
    for k in range(scene.substeps):
        t = time.perf_counter()
        if k == 0:  # the collision pipeline's and the solver's kernels compile on their first launch
            with step(log, f"  substep 1/{scene.substeps} (collision and solver, first launch)", compiles=True):
                pipeline.collide(s0, contacts)
                solver.step(s0, s1, control, contacts, scene.dt)
                wp.synchronize_device(model.device)
        else:
            pipeline.collide(s0, contacts)
            solver.step(s0, s1, control, contacts, scene.dt)
            wp.synchronize_device(model.device)
        times.append(time.perf_counter() - t)
        s0, s1 = s1, s0
        q.append(s0.joint_q.numpy().copy())
        qd.append(s0.joint_qd.numpy().copy())
        rows.append(solver._constraint_count.numpy().tolist())
        impulses.append(float(np.abs(solver._impulses.numpy()).max(initial=0.0)))
        log(f"  substep {k + 1}/{scene.substeps}: {times[-1] * 1e3:.1f} ms, rows per world {rows[-1][:4]}{'...' if len(rows[-1]) > 4 else ''}")
    out = {"scene": scene.name, "kind": "contact", "robot": scene.robot, "worlds": scene.batch, "boxes": scene.boxes,
           "solver": scene.solver, "options": scene.options(scene.solver), "device": str(model.device), "construct_seconds": construct,
           "first_substep_seconds": times[0], "seconds_per_substep": float(np.median(times[1:])) if len(times) > 1 else times[0],
           "rows_per_world": rows, "impulse_max": impulses, "joint_qd_max": float(np.abs(np.array(qd)).max())}
    if hasattr(solver, "report"):
        out["branch"] = {k: v for k, v in solver.report().items() if k != "solvers"}
    out["trajectory"] = {"joint_q": np.array(q), "joint_qd": np.array(qd)}
    return out


def write(result: dict, out_dir: str | os.PathLike) -> tuple[Path, Path]:
    """``<scene>.npz`` (the trajectory) and ``<scene>.json`` (the rest) in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    trajectory = result["trajectory"]
    npz, js = out / f"{result['scene']}.npz", out / f"{result['scene']}.json"
    np.savez(npz, **trajectory)
    js.write_text(json.dumps({k: v for k, v in result.items() if k != "trajectory"}, indent=2, default=str))
    return npz, js


def regress(scene: ContactScene, device=None, log=print):
    """Branch and native side by side from the same state every substep, the contact gate at each:
    ``scene_common.GateRow``."""
    from newton_branch.verify import contact as gate

    from .scene_common import GateRow

    w = _worlds(scene, device, log)
    with step(log, f"{scene.name}: building the native and branch contact solvers", compiles=True):
        native, ours = make_solver(scene, w, "native"), make_solver(scene, w, "branch")
    with step(log, f"{scene.name}: branch and native side by side, {plural(scene.substeps, 'substep')} on {w.model.device}", compiles=True):
        pairs = gate.lockstep(native, ours, w, scene.substeps, scene.dt)
    passed, reason, worst = gate.verdict(pairs)
    if passed:
        reason += f"; branch replaced sizes {ours.replaced}"
    row = {"batch": scene.batch, "position_error_max": None, "rotation_error_max": None, "success_rate": None, "cost_total": None,
           "substeps": scene.substeps, "rows_max": max(int((n["count"] + n["prop_count"]).max(initial=0)) for n, _ in pairs),
           "impulse_max": max(float(max(np.abs(n["impulses"]).max(initial=0.0), np.abs(n["prop_impulses"]).max(initial=0.0)))
                              for n, _ in pairs)}  # dense and propagation rows per world
    branch = {**row, "replaced": ours.replaced, "native_groups": {str(k): v for k, v in ours.native_groups.items()}, "worst": worst}
    return GateRow(scene.name, passed, reason, branch, dict(row), kind="contact")
