"""README.md runs as printed, so it cannot drift from the code.

* Every fenced ``python`` block runs in a fresh process (working directory: an empty temporary folder) and
  must exit 0 and print what the ``text`` block after it shows, number for number in form (the digits may
  differ with the configuration ``auto`` picks; the words, the line count and where numbers stand may not).
* Every block is the file of ``examples/`` its first line names (``# examples/NAME.py: ...``), character for
  character, so the examples and the README cannot part either. A block that cannot run alone is marked by
  an HTML comment on the line before it, ``<!-- fragment: NAME -->``, and skipped by that name.
* The speed tables of the status paragraph are recomputed from the committed benchmark results they name
  (``<!-- status table: bench/results/....json -->`` before each).

The blocks run with Warp's CPU optimization level of the rest of the suite (``conftest.py``:
``NEWTON_BRANCH_TEST_OPT``, default 0): the code is the README's, only its kernels compile faster.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FRAGMENT = re.compile(r"^<!--\s*fragment:\s*([\w.-]+)\s*-->$")
EXAMPLE = re.compile(r"^# (examples/[\w-]+\.py)\b")
STATUS = re.compile(r"^<!--\s*status table:\s*(\S+)\s*-->$")
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
TIMEOUT_S = 900  # a cold block on a loaded 2-core machine; warm ones take seconds
# blocks over ~30 s with a cold Warp kernel cache on the 2-core machine (quickstart_contact: 31 s, the collision
# pipeline's and Steel's kernels; the others 9-12 s): the slow tier
SLOW_BLOCKS = {"quickstart_contact"}
RUNNER = """import os, runpy, sys
import warp as wp
wp.config.optimization_level = int(os.environ.get("NEWTON_BRANCH_TEST_OPT", "0"))
sys.argv = [sys.argv[1]]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


@dataclass
class Block:
    """A fenced ``python`` block: its code, the 1-based line of its fence, the example file or fragment name
    it carries, and the ``text`` block that follows it (what it prints), if any."""

    code: str
    line: int
    example: str | None
    fragment: str | None
    expected: str | None

    @property
    def name(self) -> str:
        return self.fragment or (Path(self.example).stem if self.example else f"line-{self.line}")


def fences(text: str) -> list[tuple[str, int, str]]:
    """``(language, line of the opening fence, body)`` of every fenced block of a Markdown text."""
    out, lines, i = [], text.splitlines(keepends=True), 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if not m:
            i += 1
            continue
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        out.append((m.group(1), i + 1, "".join(lines[i + 1 : j])))
        i = j + 1
    return out


def python_blocks(text: str) -> list[Block]:
    """The ``python`` blocks of a Markdown text, each with its marker and the ``text`` block after it (when
    nothing but a line of prose stands between them)."""
    lines = text.splitlines()
    found = fences(text)
    blocks = []
    for k, (lang, line, body) in enumerate(found):
        if lang != "python":
            continue
        before = next((lines[n].strip() for n in range(line - 2, -1, -1) if lines[n].strip()), "")
        fragment = FRAGMENT.match(before)
        example = EXAMPLE.match(body.splitlines()[0]) if body.strip() else None
        expected = None
        if k + 1 < len(found) and found[k + 1][0] == "text":
            end_of_block = line + body.count("\n") + 1  # the closing fence's line
            between = [s for s in lines[end_of_block : found[k + 1][1] - 1] if s.strip()]
            if len(between) <= 1:
                expected = found[k + 1][2]
        blocks.append(Block(body, line, example.group(1) if example else None, fragment.group(1) if fragment else None, expected))
    return blocks


def masked(text: str) -> list[str]:
    """Lines of ``text`` with white space folded and every number replaced by ``#``: the form of an output."""
    return [NUMBER.sub("#", " ".join(line.split())) for line in text.strip().splitlines()]


BLOCKS = python_blocks(README.read_text())


def test_the_readme_has_runnable_blocks_and_few_fragments():
    runnable = [b for b in BLOCKS if not b.fragment]
    assert len(runnable) >= 4, [b.name for b in BLOCKS]
    assert len([b for b in BLOCKS if b.fragment]) <= 2, "keep the fragments few: a README block should run as printed"
    names = [b.name for b in BLOCKS]
    assert len(set(names)) == len(names), names


@pytest.mark.parametrize("block", [b for b in BLOCKS if not b.fragment], ids=lambda b: b.name)
def test_every_block_is_its_example_file(block):
    assert block.example, f"README.md line {block.line}: a Python block starts with '# examples/NAME.py: ...' or is marked a fragment"
    path = ROOT / block.example
    assert path.is_file(), f"README.md line {block.line} names {block.example}, which does not exist"
    assert path.read_text() == block.code, f"{block.example} and the README block at line {block.line} differ: copy one onto the other"
    assert block.expected, f"README.md line {block.line}: show what {block.example} prints in a ```text block after it"


@pytest.mark.parametrize("block", [pytest.param(b, marks=pytest.mark.slow) if b.name in SLOW_BLOCKS else b for b in BLOCKS],
                         ids=lambda b: b.name)
def test_the_readme_block_runs_as_printed(block, tmp_path):
    if block.fragment:
        pytest.skip(f"fragment {block.fragment!r} (marked in README.md at line {block.line})")
    script = tmp_path / f"{block.name}.py"
    script.write_text(block.code)
    (tmp_path / "runner.py").write_text(RUNNER)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    run = subprocess.run([sys.executable, "runner.py", script.name], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=TIMEOUT_S)
    assert run.returncode == 0, f"README.md line {block.line} ({block.example}) failed:\n{run.stderr[-3000:]}"
    assert "Module " not in run.stdout, "Warp's module-load lines are quiet by default"
    assert masked(run.stdout) == masked(block.expected), (
        f"README.md line {block.line}: {block.example} now prints\n{run.stdout}\nwhere the README shows\n{block.expected}")


def status_table(path: Path) -> str:
    """The README's speed table of a benchmark result (``bench/ik.py``'s JSON): per robot and batch, branch's
    best time over native's, ``gate`` where the cell has no gate-passing branch row."""
    d = json.loads(path.read_text())
    head = "| robot | " + " | ".join(f"B = {b}" for b in d["batches"]) + " |"
    rows = [head, "|---|" + "---:|" * len(d["batches"])]
    for robot in d["robots"]:
        cells = [d["ratios"].get(f"{robot}/{b}", {}).get("branch_best_over_native") for b in d["batches"]]
        rows.append(f"| {robot} | " + " | ".join("gate" if v is None else f"{v:.2f}" for v in cells) + " |")
    return "\n".join(rows)


def test_status_tables_come_from_the_committed_results():
    lines = README.read_text().splitlines()
    marked = [(n, STATUS.match(line.strip()).group(1)) for n, line in enumerate(lines) if STATUS.match(line.strip())]
    assert len(marked) >= 1
    for n, path in marked:
        assert (ROOT / path).is_file(), f"README.md line {n + 1}: {path} is not committed"
        expected = status_table(ROOT / path).splitlines()
        assert lines[n + 1 : n + 1 + len(expected)] == expected, f"README.md line {n + 1}: the table differs from {path}"


def test_the_parser_finds_markers_examples_and_outputs():
    """The checks above can fail: a fragment is found by name, a block's example header and output are read,
    a changed output no longer matches."""
    text = ("intro\n\n<!-- fragment: sketch -->\n```python\nsolver.step(q)\n```\n\n```python\n# examples/demo.py: a demo\n"
            "print(1)\n```\n\nprints\n\n```text\nsolved 4 of 4, error 1.5e-04 mm\n```\n")
    sketch, demo = python_blocks(text)
    assert (sketch.fragment, sketch.name, sketch.expected) == ("sketch", "sketch", None)
    assert (demo.example, demo.name, demo.code) == ("examples/demo.py", "demo", "# examples/demo.py: a demo\nprint(1)\n")
    assert masked(demo.expected) == masked("solved 3 of 4,  error 2e-4 mm") == ["solved # of #, error # mm"]
    assert masked(demo.expected) != masked("solved 4 of 4 problems, error 1.5e-04 mm")
