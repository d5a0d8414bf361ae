"""README.md runs as printed, so it cannot drift from the code.

* Every fenced ``python`` block runs in a fresh process (working directory: an empty temporary folder) and
  must exit 0 and print what the ``text`` block after it shows, number for number in form (the digits may
  differ with the configuration ``auto`` picks; the words, the line count and where numbers stand may not).
* Every block is the file of ``examples/`` its first line names (``# examples/NAME.py: ...``), character for
  character, so the examples and the README cannot part either. A block that cannot run alone is marked by
  an HTML comment on the line before it, ``<!-- fragment: NAME -->``, and skipped by that name.
* The speed tables of the status paragraph are recomputed from the committed benchmark results they name
  (``<!-- status table: bench/results/....json -->`` before each).
* Every ``bash`` block whose last command is ``newton-branch ...`` and that a ``text`` block follows (the main
  job, the scene file's run) runs as printed in a fresh process (a file of the checkout it names copied beside
  it; the CPU; an empty tuning cache) and must print that block's form; a ``toml`` block is the file of
  ``examples/`` its first line names.
* Every other number of the prose is a claim of ``CLAIMS``, recomputed from the code or a committed file.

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

from newton_branch import __version__
from newton_branch.verify.ik import GATE_RELATIVE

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
SLOW_COMMANDS = {"newton-branch ik --compare native"}  # the main job: native's and branch's kernels, minutes cold
# what a command's output may differ in by machine, and a gate's reason (which of its two criteria passed)
VARIES = [(re.compile(r"\bon (cpu|cuda:\d+) \([^)]*\)"), "on DEVICE"), (re.compile(r"^(matched accuracy\s+\w+).*$"), r"\1: REASON")]
CLI_RUNNER = """import os, sys
import warp as wp
wp.config.optimization_level = int(os.environ.get("NEWTON_BRANCH_TEST_OPT", "0"))
from newton_branch.apps.cli import main
sys.exit(main(sys.argv[1:]))
"""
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


@dataclass
class Command:
    """A ``bash`` block's last command when it is ``newton-branch ...``, the block's line, and what it prints."""

    command: str
    line: int
    expected: str | None


def command_blocks(text: str) -> list[Command]:
    """The ``bash`` blocks ending in one ``newton-branch`` command that a ``text`` block follows (with at most
    one line of prose between them): the commands the README shows the output of."""
    lines, found, out = text.splitlines(), fences(text), []
    for k, (lang, line, body) in enumerate(found):
        last = body.strip().split("&&")[-1].split("#")[0].strip() if body.strip() else ""
        if lang != "bash" or not last.startswith("newton-branch ") or k + 1 >= len(found) or found[k + 1][0] != "text":
            continue
        between = [x for x in lines[line + body.count("\n") + 1 : found[k + 1][1] - 1] if x.strip()]
        if len(between) <= 1:
            out.append(Command(last, line, found[k + 1][2]))
    return out


def normalized(text: str) -> list[str]:
    """``masked`` lines with what varies by machine (``VARIES``) replaced."""
    out = []
    for line in masked(text):
        for pattern, replacement in VARIES:
            line = pattern.sub(replacement, line)
        out.append(line)
    return out


BLOCKS = python_blocks(README.read_text())
COMMANDS = command_blocks(README.read_text())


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


def test_the_main_job_and_the_scene_file_are_shown_with_their_output():
    commands = [c.command for c in COMMANDS]
    assert commands[:1] == ["newton-branch ik --compare native"], commands  # the README's first command
    assert any(c.startswith("newton-branch run examples/") for c in commands), commands
    tomls = [(line, body) for lang, line, body in fences(README.read_text()) if lang == "toml"]
    assert tomls, "the README shows a scene file"
    for line, body in tomls:
        example = re.match(r"^# (examples/[\w-]+\.toml)\b", body)
        assert example, f"README.md line {line}: a toml block starts with '# examples/NAME.toml: ...'"
        assert (ROOT / example.group(1)).read_text() == body, f"{example.group(1)} and the README block at line {line} differ"
        assert re.search(r'^solver = "branch"', body, re.M) and len(body.splitlines()) <= 5, "five lines at most, solver = \"branch\""


@pytest.mark.parametrize("command", [pytest.param(c, marks=pytest.mark.slow) if c.command in SLOW_COMMANDS else c for c in COMMANDS],
                         ids=lambda c: c.command.split(" ", 2)[1] + f"-line-{c.line}")
def test_the_readme_command_runs_as_printed(command, tmp_path):
    import shlex
    import shutil

    argv = shlex.split(command.command)[1:]
    for arg in argv:  # a file of the checkout the command names, where the command expects it
        if (ROOT / arg).is_file():
            (tmp_path / arg).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(ROOT / arg, tmp_path / arg)
    (tmp_path / "cli_runner.py").write_text(CLI_RUNNER)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(CUDA_VISIBLE_DEVICES="", NEWTON_BRANCH_TUNING=str(tmp_path / "no-tuning.json"))  # the CPU, no tuned cell
    run = subprocess.run([sys.executable, "cli_runner.py", *argv], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=TIMEOUT_S)
    assert run.returncode == 0, f"README.md line {command.line}: {command.command} failed:\n{run.stderr[-3000:]}"
    assert normalized(run.stdout) == normalized(command.expected), (
        f"README.md line {command.line}: {command.command} now prints\n{run.stdout}\nwhere the README shows\n{command.expected}")
    assert "does not exist" not in run.stderr and "Module " not in run.stdout


def status_table(path: Path) -> str:
    """The README's speed table of a benchmark result (``bench/ik.py``'s JSON): per robot and batch, branch's
    best time over native's, ``gate`` where the cell has no gate-passing branch row, ``-`` where it was not measured."""
    d = json.loads(path.read_text())
    head = "| robot | " + " | ".join(f"B = {b}" for b in d["batches"]) + " |"
    rows = [head, "|---|" + "---:|" * len(d["batches"])]
    for robot in d["robots"]:
        cells = [d["ratios"].get(f"{robot}/{b}") for b in d["batches"]]
        rows.append(f"| {robot} | " + " | ".join("-" if c is None else "gate" if c.get("branch_best_over_native") is None
                                                 else f"{c['branch_best_over_native']:.2f}" for c in cells) + " |")
    return "\n".join(rows)


def test_status_tables_come_from_the_committed_results():
    lines = README.read_text().splitlines()
    marked = [(n, STATUS.match(line.strip()).group(1)) for n, line in enumerate(lines) if STATUS.match(line.strip())]
    assert len(marked) >= 1
    for n, path in marked:
        assert (ROOT / path).is_file(), f"README.md line {n + 1}: {path} is not committed"
        expected = status_table(ROOT / path).splitlines()
        assert lines[n + 1 : n + 1 + len(expected)] == expected, f"README.md line {n + 1}: the table differs from {path}"


PROSE_NUMBER = re.compile(r"(?<![\w.])(\d+(?:\.\d+)*)(?:x|%)?(?!\w)")  # 17, 0.2%, 2x, 0.1.0; not ur10, H100, sm_90
CPU_MAP = ROOT / "bench" / "results" / "cpu-2core" / "ik-cost" / "ik.json"


def prose(text: str) -> list[tuple[int, str]]:
    """``(first line, paragraph)`` of the text outside fenced blocks, tables, headings and HTML comments, each
    paragraph on one line, inline code and link targets removed (they quote commands and forms, not facts)."""
    out, para, fenced = [], [], False
    for n, line in enumerate(text.splitlines() + [""], 1):
        if line.startswith("```"):
            fenced = not fenced
        stripped = line.strip()
        if fenced or line.startswith("```") or not stripped or stripped.startswith(("|", "#", "<!--")):
            if para:
                out.append((para[0][0], re.sub(r"\]\([^)]*\)", "]", re.sub(r"`[^`]*`", "", " ".join(t for _, t in para)))))
            para = []
            continue
        para.append((n, stripped))
    return out


def _ik_defaults():
    from newton_branch.apps import cli, cli_ik

    args = cli._parser().parse_args(["ik"])
    return cli_ik.IK_DEFAULT_BATCH, args.starts, args.iterations


def _cpu_check_worst() -> float:
    """The worst predicted / measured time of the shipped cost model on the committed CPU measurements (the map
    it was fitted to and the command runs held out of the fit), as a factor >= 1."""
    from bench import fit_cost_model
    from newton_branch.tuning import costmodel

    result = fit_cost_model.check(costmodel.shipped(), [CPU_MAP, *sorted(fit_cost_model.CPU_RUNS.glob("*.json"))])
    worst = result["classes"]["cpu"]["overall"]["worst_ratio"]
    return max(worst, 1.0 / worst)


def _every_configuration_up_to() -> int:
    d = json.loads(CPU_MAP.read_text())
    return max(b for b in d["batches"] if {r["config"] for r in d["rows"] if r["B"] == b and r["solver"] == "branch"} >= set(d["configs"]))


def _below_what_ours_is_faster() -> str:
    from newton_branch.apps import compare

    s = {"native_ms": 1.0, "ratio_to_native": 1.0, "compare": {"native_timing": "", "gate_passed": True, "gate_reason": ""}}
    return re.search(r"below (\d+): ours faster", compare.describe(s)[1]).group(1)


def _exit_status_of_an_input_error() -> int:
    from newton_branch.apps import cli

    return cli.main(["plan", "no/such/robot.urdf"])


# every number of the README's prose: a pattern and what its number must be, from the code or a committed file
CLAIMS = [
    (r"\((\d+) problems, (\d+) starts, (\d+) LM iterations\)", lambda m: tuple(map(int, m.groups())) == _ik_defaults()),
    (r"(\d+)-core CPU", lambda m: int(m.group(1)) == json.loads(CPU_MAP.read_text())["machine"]["cores"]),
    (r"below (\d+) branch is faster", lambda m: m.group(1) == _below_what_ours_is_faster()),
    (r"at most (\d+\.\d+)% above", lambda m: float(m.group(1)) == pytest.approx(100 * GATE_RELATIVE)),
    (r"agree within (\d+)x", lambda m: _cpu_check_worst() <= int(m.group(1))),
    (r"Status \((\d+\.\d+\.\d+)\)", lambda m: m.group(1) == __version__),
    (r"complete (\d+)-start IK", lambda m: {json.loads((ROOT / "bench/results" / f).read_text())["protocol"]["starts"]
                                              for f in ("h100/ik.json", "h200/ik-block128.json")} == {int(m.group(1))}),
    (r"up to B = (\d+)", lambda m: int(m.group(1)) == _every_configuration_up_to()),
    (r"exit status (\d+)", lambda m: int(m.group(1)) == _exit_status_of_an_input_error()),
]


def unchecked_numbers(text: str, claims=CLAIMS) -> tuple[list[str], list[str]]:
    """``(wrong, unclaimed)``: the claims whose number is not what the code or the file says, and the numbers
    of the prose no claim covers, each with its README line."""
    wrong, unclaimed = [], []
    for line, paragraph in prose(text):
        covered = []
        for pattern, holds in claims:
            for m in re.finditer(pattern, paragraph):
                covered += [m.span(g) for g in range(1, (m.lastindex or 0) + 1)]
                if not holds(m):
                    wrong.append(f"README.md paragraph at line {line}: {m.group(0)!r} is no longer true")
        for m in PROSE_NUMBER.finditer(paragraph):
            if not any(a <= m.start(1) and m.end(1) <= b for a, b in covered):
                unclaimed.append(f"README.md paragraph at line {line}: {m.group(0)!r} in ...{paragraph[max(0, m.start() - 60) : m.end() + 30]}...")
    return wrong, unclaimed


def test_every_number_of_the_prose_comes_from_the_code_or_a_committed_file(capsys):
    wrong, unclaimed = unchecked_numbers(README.read_text())
    capsys.readouterr()  # the input error's line
    assert not wrong, wrong
    assert not unclaimed, ("numbers no claim checks: tie each to the code or a committed file in CLAIMS, or drop it", unclaimed)


def test_the_number_check_can_fail():
    """A stale figure (the fast tier's old count), a changed default and a wrong version are all caught."""
    text = ("Intro.\n\nThe fast tier: 467 passed in 2 min 5 s.\n\n```bash\nx 12\n```\n\n| a | 3 |\n\n"
            "Main job (64 problems, 17 starts, 25 LM iterations); Status (9.9.9): `took 0.40 ms`.\n")
    wrong, unclaimed = unchecked_numbers(text)
    assert [w.split(": ", 1)[1] for w in wrong] == ["'(64 problems, 17 starts, 25 LM iterations)' is no longer true",
                                                    "'Status (9.9.9)' is no longer true"]
    assert [u.split(": ", 1)[1].split(" in ")[0] for u in unclaimed] == ["'467'", "'2'", "'5'"]  # not the fenced 12, the table's 3, the code's 0.40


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
