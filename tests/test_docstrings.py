"""Docstrings state contracts (shapes, units, raises): none spans more than 15 lines in the package
(``newton_branch/``, ``adapters/``, ``scenes/``) or in ``bench/``; measurements and their reasons live in
``docs/decisions.md`` and ``bench/README.md``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 15
FOLDERS = ("newton_branch", "adapters", "scenes", "bench")
NOT_YET: dict[str, str] = {}  # path -> docstring name still to shorten (none)


def long_docstrings(path: Path) -> list[tuple[str, int]]:
    """``(name, lines)`` of every module, class or function docstring of ``path`` over ``MAX_LINES`` source lines."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and ast.get_docstring(node) is not None:
            literal = node.body[0].value
            lines = literal.end_lineno - literal.lineno + 1
            if lines > MAX_LINES:
                out.append((getattr(node, "name", "<module>"), lines))
    return out


FILES = sorted(p for folder in FOLDERS for p in (ROOT / folder).rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(ROOT)) for p in FILES])
def test_no_docstring_over_15_lines(path):
    found = [(name, n) for name, n in long_docstrings(path) if NOT_YET.get(str(path.relative_to(ROOT))) != name]
    assert not found, f"{path.relative_to(ROOT)}: docstrings over {MAX_LINES} lines {found}; state the contract, move the rest to docs/"


def test_the_check_sees_a_long_docstring(tmp_path):
    long = tmp_path / "long.py"
    long.write_text('def f():\n    """' + "\n".join(["line"] * 16) + '"""\n')
    assert long_docstrings(long) == [("f", 16)]
    assert set(NOT_YET) <= {str(p.relative_to(ROOT)) for p in FILES}
