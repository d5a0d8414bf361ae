"""``regress``'s verdict and table: branch against native under the matched-accuracy gate, one row per scene."""

from __future__ import annotations

from collections.abc import Sequence

from .scene_common import GateRow
from .scenes import RunResult


def gate(branch: RunResult, native: RunResult) -> tuple[bool, str]:
    """``verify.ik.gate`` of ``branch`` against ``native`` (metrics and total cost) as ``(passed, reason)``; a
    failed verdict also says on how many problems branch trails and leads (``compare_problems``)."""
    from newton_branch.verify import ik as verify_ik

    g = verify_ik.gate(branch.metrics, native.metrics, branch.costs, native.costs)
    reason = g["reason"]
    if not g["passed"]:
        pp = g["per_problem"]
        reason += f" ({verify_ik.describe_problems(pp)}; worst: problem {pp['worst_problem']})"
    return g["passed"], reason


def format_table(rows: Sequence[GateRow]) -> str:
    """Fixed-width tables: per IK or trajectory scene the batch, position / rotation max error and success
    of both solvers, total costs and the gate; then, for contact scenes (``kind == "contact"``), the worlds,
    substeps, the most contact rows per world, branch's worst relative difference from native (the gate:
    2e-4), the sizes branch replaced and the gate."""
    ik_rows = [r for r in rows if r.kind != "contact"]
    contact_rows = [r for r in rows if r.kind == "contact"]
    out = []
    if ik_rows or not contact_rows:
        out.append(_table(("scene", "B", "pos max br/nat [mm]", "rot max br/nat [mrad]", "solved br/nat", "cost br/nat", "gate"),
                          [_ik_line(r) for r in ik_rows]))
    if contact_rows:
        out.append(_table(("contact scene", "worlds", "substeps", "rows max", "worst diff", "branch replaced", "gate"),
                          [_contact_line(r) for r in contact_rows]))
    return "\n\n".join(out)


def _verdict(r: GateRow) -> str:
    return "pass" if r.passed else "FAIL " + r.reason


def _ik_line(r: GateRow) -> tuple:
    if r.branch is None or r.native is None:
        return (r.scene, "-", "-", "-", "-", "-", f"ERROR {r.reason}")
    b, n = r.branch, r.native

    def pair(key, s=1.0, fmt="{:.3g}"):
        if b[key] is None:
            return "-"
        return f"{fmt.format(b[key] * s)} / {fmt.format(n[key] * s)}"

    return (r.scene, str(b["batch"]), pair("position_error_max", 1e3), pair("rotation_error_max", 1e3),
            pair("success_rate", 100, "{:.0f}%"), pair("cost_total"), _verdict(r))


def _contact_line(r: GateRow) -> tuple:
    if r.branch is None:
        return (r.scene, "-", "-", "-", "-", "-", f"ERROR {r.reason}")
    b = r.branch
    replaced = ", ".join(f"{n} dofs" for n in b.get("replaced", ())) or "none"
    return (r.scene, str(b["batch"]), str(b.get("substeps", "-")), str(b.get("rows_max", "-")), f"{b['worst']:.1e}", replaced,
            _verdict(r))


def _table(head: tuple, lines: list) -> str:
    widths = [max(len(head[i]), *(len(line[i]) for line in lines)) if lines else len(head[i]) for i in range(len(head) - 1)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths) + "  {}"
    out = [fmt.format(*head), fmt.format(*("-" * w for w in widths), "-" * 4)]
    out += [fmt.format(*line) for line in lines]
    return "\n".join(out)
