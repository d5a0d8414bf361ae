"""Layering: the planner imports no Warp; the core never imports the adapters."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PLANNER_MODULES = ["articulation", "blocksets", "symbolic", "order", "planner", "plan_types", "report", "units"]

NO_WARP_SCRIPT = r"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "warp" or name.startswith("warp.") or name == "newton" or name.startswith("newton."):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
import newton_branch as br
from newton_branch import symbolic
from newton_branch.blocksets import TangentSet, TwistSet
robot = br.Articulation(parent=(-1, 0, 1, 1), dof_width=(6, 1, 1, 1))
u = TangentSet(robot, instances=2, frames=None)
x = TwistSet(u)
sym = symbolic.build(2, [symbolic.TermSpec("reach", "residual", 3, (x[[2, 3]],)),
                         symbolic.TermSpec("damping", "damping", 0, (u.all(),), stored=False)])
plan = br.plan(sym, br.order.tree(u))
r = plan.report()
assert (r.fronts, r.depth, r.nnz_L) == (4, 3, 21 + 3 * 7), (r.fronts, r.depth, r.nnz_L)
assert not any(m == "warp" or m.startswith("warp.") for m in sys.modules)
print("ok", r.fronts)
"""


def test_planner_runs_without_warp():
    res = subprocess.run([sys.executable, "-c", NO_WARP_SCRIPT], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "ok 4"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.add(("." * node.level) + (node.module or ""))
    return out


def test_planner_modules_do_not_import_warp():
    for name in PLANNER_MODULES:
        imports = _imports(ROOT / "newton_branch" / f"{name}.py")
        assert not any(i == "warp" or i.startswith("warp.") for i in imports), (name, imports)


def test_core_does_not_import_adapters():
    for path in (ROOT / "newton_branch").glob("*.py"):
        imports = _imports(path)
        assert not any("adapters" in i or i.startswith("newton") and not i.startswith("newton_branch") for i in imports), (path.name, imports)


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    command = 'python3 -m venv .venv && . .venv/bin/activate && pip install -e ".[test]" && python -m pytest'
    assert command in readme and command in ci
