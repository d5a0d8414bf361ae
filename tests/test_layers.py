"""Layering: each folder of ``newton_branch/`` has one job, and the imports between them say so.

The import graph is read from the source (every ``import`` statement, at module level or inside a
function), with ``adapters/`` as the installed ``newton_branch.adapters``. Checked here:

* ``plan/`` and ``schedule/`` import no Warp (or Newton), directly or through what they import, and
  plan and schedule for real in a process where importing Warp fails;
* the layers stack: the core (``LAYER_DEPENDS``), then ``newton_ik/`` (Newton's IK plumbing), then
  ``baselines/``, then ``adapters/`` (Newton translations), then ``apps/``; every import goes down or
  sideways within its own layer (``ALLOWED``), never up: the core imports no Newton, ``baselines/``
  imports no ``adapters/`` or ``apps/``;
* ``reference/`` imports no ``codegen/`` or ``runtime/``; ``verify/`` (the gates) imports no ``apps/``, no
  Warp and no Newton;
* no module only re-exports names from another (package ``__init__.py`` files aside);
* no module imports another in a circle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "newton_branch"
# what each layer may import from the project (besides itself); apps and adapters sit on top
LAYER_DEPENDS = {
    "problem": {"units", "version"},
    "plan": {"problem", "units"},
    "schedule": {"units"},
    "codegen": {"problem", "plan", "schedule", "units", "version"},
    "runtime": {"codegen", "problem", "plan", "schedule", "units", "version"},
    "reference": {"problem", "plan", "units"},
    "verify": set(),  # the gates: pure numpy, read solvers through their attributes
    "tuning": {"schedule", "plan", "problem", "codegen", "units", "version"},  # below adapters/ and apps/
    "assets": set(),
    "registry": set(),
    "units": set(),
    "version": set(),
    "": {"version"},  # the package root: lazy attributes only
}
CORE = set(LAYER_DEPENDS)
# the layers that know Newton, bottom to top: each may import the core and the layers below it
STACK = ("newton_ik", "baselines", "adapters", "apps")
ALLOWED = {**LAYER_DEPENDS, **{top: CORE | set(STACK[:i]) for i, top in enumerate(STACK)}}
WARP_FREE = ("plan", "schedule", "verify")


def _module_files() -> dict[str, Path]:
    """Module name -> source file, for the core and the adapters (installed as newton_branch.adapters)."""
    out = {}
    for base, prefix in ((ROOT / PACKAGE, PACKAGE), (ROOT / "adapters", f"{PACKAGE}.adapters")):
        for path in base.rglob("*.py"):
            parts = list(path.relative_to(base).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join([prefix, *parts])] = path
    return out


MODULES = _module_files()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


@cache
def imports_of(name: str) -> frozenset:
    """Every module ``name`` imports: project modules by full name, others by their top-level name."""
    tree = ast.parse(MODULES[name].read_text())
    package = name if _is_package(name) else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                out.add(_project(alias.name) or alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                out.add(sub if sub in MODULES else (_project(target) or target.split(".")[0]))
    out.discard(name)
    return frozenset(out)


def _project(name: str) -> str | None:
    """The project module ``name`` names (itself or its closest enclosing package), or None."""
    while name:
        if name in MODULES:
            return name
        name = name.rpartition(".")[0]
    return None


def layer(name: str) -> str:
    """``problem``, ``plan``, ..., ``apps``, ``adapters``; top-level modules by their own name; ``""`` the root."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else ""


def only_reexports(name: str) -> bool:
    """A module whose body (after its docstring) is import statements and ``__all__`` only: a path that
    re-exports another's names. Package ``__init__.py`` files gather their package's names and are not asked."""
    body = ast.parse(MODULES[name].read_text()).body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
        body = body[1:]

    def exporting(n) -> bool:
        return isinstance(n, (ast.Import, ast.ImportFrom)) or (
            isinstance(n, (ast.Assign, ast.AnnAssign)) and any(getattr(t, "id", None) == "__all__" for t in getattr(n, "targets", [n.target] if hasattr(n, "target") else [])))

    return bool(body) and all(exporting(n) for n in body)


def project_imports(name: str) -> set:
    return {m for m in imports_of(name) if m in MODULES}


def test_the_folders_exist_with_one_job_each():
    for folder in ("problem", "plan", "schedule", "codegen", "runtime", "reference", "tuning", "verify", "baselines", "apps", "assets"):
        assert (ROOT / PACKAGE / folder / "__init__.py").is_file(), folder
        assert ast.get_docstring(ast.parse((ROOT / PACKAGE / folder / "__init__.py").read_text())), f"{folder}/__init__.py states its job"
    assert (ROOT / "adapters" / "__init__.py").is_file()


@pytest.mark.parametrize("name", sorted(MODULES))
def test_layer_imports_only_what_its_layer_may(name):
    own = layer(name)
    bad = sorted(m for m in project_imports(name) if layer(m) != own and layer(m) not in ALLOWED[own])
    assert not bad, f"{name} ({own or 'root'}) imports {bad}; the {own or 'root'} layer may import {sorted(ALLOWED[own])}"


def test_every_module_has_a_layer():
    assert {layer(n) for n in MODULES} <= set(ALLOWED), sorted({layer(n) for n in MODULES} - set(ALLOWED))


def test_the_layer_check_can_fail():
    """The rule above refuses what it must: an upward import in each direction the issue names."""
    assert "adapters" not in ALLOWED["baselines"] and "apps" not in ALLOWED["baselines"]
    assert not {"newton_ik", "baselines", "adapters", "apps"} & ALLOWED["runtime"]
    assert "baselines" in ALLOWED["adapters"] and "adapters" not in ALLOWED["newton_ik"]


def test_core_imports_no_adapters_or_apps():
    for name in MODULES:
        if layer(name) in CORE:
            hits = [m for m in project_imports(name) if layer(m) in STACK]
            assert not hits, f"{name} imports {hits}"
            assert "newton" not in imports_of(name), f"{name} imports newton; only {', '.join(STACK)} know Newton"


def test_no_module_only_re_exports():
    """Code that moved leaves no module behind at its old path; importers use the new one."""
    reexports = sorted(n for n in MODULES if not _is_package(n) and only_reexports(n))
    assert not reexports, f"modules that only re-export names: {reexports}"


def test_the_re_export_check_can_fail(tmp_path, monkeypatch):
    mod = tmp_path / "shim.py"
    mod.write_text('"""A shim."""\n\nfrom newton_branch.tuning.configs import AUTO  # noqa: F401\n\n__all__ = ["AUTO"]\n')
    monkeypatch.setitem(MODULES, f"{PACKAGE}.shim", mod)
    assert only_reexports(f"{PACKAGE}.shim")
    mod.write_text('"""Not a shim."""\n\nfrom newton_branch.tuning.configs import AUTO\n\nDEFAULT = AUTO\n')
    assert not only_reexports(f"{PACKAGE}.shim")


def test_robot_loading_and_the_contact_worlds_live_in_apps():
    """``apps.robots`` and ``apps.worlds`` build scenes, they translate nothing: importing the contact adapter
    imports neither."""
    assert not any(layer(m) == "apps" for m in project_imports(f"{PACKAGE}.adapters.contact"))


def test_tuning_sits_below_adapters_and_apps():
    for name in MODULES:
        if layer(name) == "tuning":
            hits = [m for m in project_imports(name) if layer(m) in ("adapters", "baselines", "apps")]
            assert not hits, f"{name} imports {hits}: adapters declare candidates and call tuning, not the other way round"


def test_the_root_exports_nothing_from_apps():
    """The facade's exports are the core's; ``br.tune`` (documented) is the one application entry, and
    ``import newton_branch`` loads no ``apps/`` module."""
    import newton_branch as br

    assert not [m for m in (*br._EXPORTS.values(), *br._MODULES.values()) if m.split(".")[1] in ("apps", "adapters", "baselines")]
    assert set(br._APPLICATIONS) == {"tune"}
    script = "import sys, newton_branch; print(any(m.startswith('newton_branch.apps') for m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0 and res.stdout.strip() == "False", res.stderr


def test_verify_imports_no_apps():
    for name in MODULES:
        if layer(name) == "verify":
            hits = [m for m in project_imports(name) if layer(m) == "apps"]
            assert not hits, f"{name} imports {hits}: the gates serve the apps, tests and benchmarks alike"


def test_the_adapters_gate_names_are_the_verify_modules():
    """``adapters.contact.gate``, ``adapters.trajectory.gate`` and ``adapters.ik``'s gate names are
    ``verify``'s: one gate, whichever package a caller reaches it through."""
    from newton_branch.adapters import ik
    from newton_branch.adapters.contact import gate as contact_gate
    from newton_branch.adapters.trajectory import gate as trajectory_gate
    from newton_branch.verify import contact, trajectory
    from newton_branch.verify import ik as verify_ik

    assert contact_gate.lockstep is contact.lockstep and contact_gate._dof_impulses is contact._dof_impulses
    assert trajectory_gate.of_solver is trajectory.of_solver
    assert ik.matched_accuracy is verify_ik.matched_accuracy and ik.compare_problems is verify_ik.compare_problems


def test_reference_imports_no_codegen_or_runtime():
    for name in MODULES:
        if layer(name) == "reference":
            hits = [m for m in project_imports(name) if layer(m) in ("codegen", "runtime")]
            assert not hits, f"{name} imports {hits}: the oracle must share no code with the generator"


def test_plan_and_schedule_import_no_warp_even_indirectly():
    for name in MODULES:
        if layer(name) not in WARP_FREE:
            continue
        seen, todo = set(), [name]
        while todo:
            m = todo.pop()
            if m in seen:
                continue
            seen.add(m)
            assert not {"warp", "newton"} & imports_of(m), f"{name} reaches {m}, which imports Warp or Newton"
            todo.extend(project_imports(m))


def test_no_import_cycles():
    graph = {name: project_imports(name) for name in MODULES}
    state, stack = {}, []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                cycle = stack[stack.index(n):] + [n]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_graph_sees_relative_and_nested_imports():
    """The checks above can fail: the reader finds a relative import and one inside a function."""
    assert f"{PACKAGE}.plan.program" in project_imports(f"{PACKAGE}.plan.planner")
    assert f"{PACKAGE}.problem.terms" in project_imports(f"{PACKAGE}.reference.oracle")  # imported inside a function
    assert layer(f"{PACKAGE}.adapters.ik.optimizer") == "adapters"


NO_WARP_SCRIPT = r"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "warp" or name.startswith("warp.") or name == "newton" or name.startswith("newton."):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
import newton_branch as br
from newton_branch.plan import symbolic
from newton_branch.problem.blocksets import TangentSet, TwistSet
from newton_branch.problem.termspec import TermSpec
robot = br.Articulation(parent=(-1, 0, 1, 1), dof_width=(6, 1, 1, 1))
u = TangentSet(robot, instances=2, frames=None)
x = TwistSet(u)
sym = symbolic.build(2, [TermSpec("reach", "residual", 3, (x[[2, 3]],)),
                         TermSpec("damping", "damping", 0, (u.all(),), stored=False)])
plan = br.plan(sym, br.order.tree(u))
r = plan.report()
assert (r.fronts, r.depth, r.nnz_L) == (4, 3, 21 + 3 * 7), (r.fronts, r.depth, r.nnz_L)
for kind in ("serial", "levels", "paths", "instance_blocks", "cooperative", "fused"):
    s = getattr(br.Schedule, kind)(plan)
    s.report()
assert not any(m == "warp" or m.startswith("warp.") for m in sys.modules)
print("ok", r.fronts)
"""


def test_planner_and_schedules_run_without_warp():
    res = subprocess.run([sys.executable, "-c", NO_WARP_SCRIPT], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok 4"


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    command = 'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" && python -m pytest'
    assert command in readme and command in ci
