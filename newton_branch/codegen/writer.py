"""Generated Warp source: one writer that owns indentation, headers with provenance, files you can open.

Warp rejects ``exec`` source, so generated code is written to a file and imported. Every file starts
with a header saying who made it, for which plan and schedule, with which versions, and its content
hash, and is named after what it is: ``<schedule>_<order>_<fronts>f_<hash>.py`` under
``$NEWTON_BRANCH_CACHE`` (default ``~/.cache/newton_branch``) ``/<version>/generated/``. A file
imports on its own in a fresh process (it imports what it needs: Warp, the operator factories of
``codegen``, the residual terms by their module and name).

The *body* (everything below the header) decides the Python module's name, ``nb_<kind>_<body hash>``:
plans whose generated bodies agree (the table-driven kernels of equal front classes, the linearize
code of equal terms) share one module and one entry in Warp's kernel cache, each with its own file.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from ..version import __version__

INDENT = "    "


class Writer:
    """Lines of Python source with the indentation kept here.

    ``w("x = 1")`` writes a line at the current depth; ``with w.block("for r in range(3):"):`` writes
    the header and indents what is written inside; ``w.blank(2)`` separates definitions. Text given
    to ``w(...)`` never carries its own leading indentation.
    """

    def __init__(self):
        self.lines: list[str] = []
        self.depth = 0

    def __call__(self, *lines: str) -> Writer:
        for line in lines:
            self.lines.append(INDENT * self.depth + line if line else "")
        return self

    @contextlib.contextmanager
    def block(self, header: str | None = None):
        """Write ``header`` (if any) and indent the lines written inside one level."""
        if header is not None:
            self(header)
        self.depth += 1
        try:
            yield self
        finally:
            self.depth -= 1

    def blank(self, n: int = 1) -> Writer:
        self.lines.extend([""] * n)
        return self

    @contextlib.contextmanager
    def definition(self, decorator: str | None, signature: str, doc: str | None = None):
        """Two blank lines, ``decorator``, ``def signature:`` and a docstring; indents the body inside."""
        self.blank(2)
        if decorator:
            self(decorator)
        with self.block(f"def {signature}:"):
            if doc:
                self(f'"""{doc}"""')
            yield self

    def text(self) -> str:
        return "\n".join(self.lines).strip("\n") + "\n"


@dataclass(frozen=True)
class Provenance:
    """What a generated file was made for (its header).

    Attributes:
        generator: The module that wrote the text, e.g. ``"newton_branch.codegen.specialized"``.
        kind: What the file holds, the first part of its name: a schedule (``serial``, ``cooperative``,
            ...) or ``linearize``.
        order: The plan's order, e.g. ``"tree(u[pelvis, ...])"``.
        fronts: The plan's front count.
        classes: The plan's front classes ``(n_e, n_s, n_own)``.
        schedule: The schedule's description.
        notes: More header lines (what the body depends on).
    """

    generator: str
    kind: str
    order: str
    fronts: int
    classes: tuple = ()
    schedule: str = ""
    notes: tuple = field(default=())

    @staticmethod
    def of(generator: str, kind: str, plan, schedule=None, notes=()) -> Provenance:
        return Provenance(generator, kind, plan.order.describe(), len(plan.fronts),
                          tuple((c.n_e, c.n_s, c.n_own) for c in plan.classes),
                          schedule.describe() if schedule is not None else "", tuple(notes))

    def order_tag(self) -> str:
        """The order as a file-name part: recipe names joined by ``+`` (``tree``, ``frames-cyclic``, ...)."""
        parts = []
        for recipe in self.order.split(" + "):
            name = recipe.split("(", 1)[0]
            time = re.search(r"time='(\w+)'", recipe)
            parts.append(f"{name}-{time.group(1)}" if time else name)
        return "+".join(parts)


@dataclass(frozen=True)
class GeneratedFile:
    """A generated module: its file, its Python module name and the imported module."""

    path: Path
    module_name: str
    text: str
    module: object


def cache_dir() -> Path:
    """``$NEWTON_BRANCH_CACHE/<version>/generated`` (default ``~/.cache/newton_branch``), created."""
    root = Path(os.environ.get("NEWTON_BRANCH_CACHE", Path.home() / ".cache" / "newton_branch"))
    path = root / __version__ / "generated"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def header(provenance: Provenance, body_hash: str) -> str:
    """The comment block every generated file starts with."""
    import warp

    classes = ", ".join(f"({e}; {s}; {o})" for e, s, o in provenance.classes[:12])
    if len(provenance.classes) > 12:
        classes += f", ... ({len(provenance.classes)} classes)"
    lines = [
        f"# Generated by {provenance.generator}; do not edit (regenerated by br.compile).",
        f"# newton-branch {__version__}, warp {warp.config.version}",
        f"# plan: {provenance.order}; {provenance.fronts} fronts; classes {classes}",
    ]
    if provenance.schedule:
        lines.append(f"# schedule: {provenance.schedule}")
    lines += [f"# {note}" for note in provenance.notes]
    lines.append(f"# content hash: sha256 {body_hash}")
    return "\n".join(lines) + "\n"


def write_module(provenance: Provenance, body: str) -> GeneratedFile:
    """Write ``header + body`` as ``<kind>_<order>_<fronts>f_<hash>.py`` in the cache and import it
    (a body already imported in this process is reused: same module, same Warp kernels)."""
    body_hash = _digest(body)
    text = header(provenance, body_hash) + "\n" + body
    name = f"{provenance.kind}_{provenance.order_tag()}_{provenance.fronts}f_{_digest(text)[:12]}.py"
    path = cache_dir() / re.sub(r"[^\w.+-]", "_", name)
    if not path.exists() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    module_name = f"nb_{provenance.kind}_{body_hash[:16]}"
    module = sys.modules.get(module_name)
    if module is None:
        module = import_file(path, module_name)
    return GeneratedFile(path, module_name, text, module)


def import_file(path: Path, module_name: str):
    """Import the Python file ``path`` as module ``module_name``."""
    spec = importlib.util.spec_from_file_location(module_name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[module_name] = module
    try:
        spec.loader.exec_module(module)
    except Exception:
        del sys.modules[module_name]
        raise
    return module
