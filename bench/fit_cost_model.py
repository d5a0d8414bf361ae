"""Fit the cost model (``newton_branch/tuning/costmodel.py``) to the committed IK benchmark maps, or check it.

    python bench/fit_cost_model.py [MAP.json ...] [--out newton_branch/tuning/cost_model.json]
    python bench/fit_cost_model.py --check [MAP_OR_RUN.json ...] [--model FILE] [--check-out FILE.json]

Default maps: every card's ``bench/results/<gpu>/ik.json`` and ``CPU_MAP`` (one session of ``bench/ik.py
--device cpu`` on the 2-core machine). Rows: native rows and gate-passing branch rows, ``rows = B x starts``,
the solved dofs from the map's ``robot_info``. One fit per device class (a map with a ``gpu``: CUDA) and
configuration of 3 rows or more, in the class's form (``costmodel.FORM_OF_CLASS``). ``--check``: predicted /
measured per device class and configuration (median, worst), of the default maps and ``CPU_RUNS`` unless
files are given: maps, or ``newton-branch ik --json`` records (its configuration's row; native's with
``--compare native``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, ROOT, write_json
from newton_branch.tuning import costmodel

CPU_MAP = RESULTS / "cpu-2core" / "ik-cost" / "ik.json"
CPU_RUNS = RESULTS / "cpu-2core" / "ik-cost" / "runs"  # newton-branch ik --compare native --json records: held-out cells
DEFAULT_MAPS = sorted(RESULTS.glob("*/ik.json")) + [CPU_MAP]
MIN_ROWS = 3


def samples_of(path: Path) -> tuple[str, dict[str, list]]:
    """``(device_class, {config: [(rows, dofs, ms), ...]})`` of one benchmark map or ``newton-branch ik`` record."""
    data = json.loads(path.read_text())
    if "time_per_solve_s" in data:
        return _samples_of_run(data)
    cuda = bool(data.get("machine", {}).get("gpu"))
    starts = int(data.get("protocol", {}).get("starts", 17))
    info = data.get("robot_info", {})
    out = defaultdict(list)
    for row in data.get("rows", []):
        dofs = info.get(row.get("robot"), {}).get("n_dofs")
        ms = row.get("ms")
        passed = row.get("solver") == "native" or (row.get("gate") or {}).get("passed")
        if dofs and ms and passed:
            out[row.get("config", "native")].append((int(row["B"]) * starts, int(dofs), float(ms)))
    return costmodel.CostModel.device_class(cuda), out


def _samples_of_run(s: dict) -> tuple[str, dict[str, list]]:
    """A ``newton-branch ik --json`` record: its solver's row (where ``--compare native`` gated it, only if it
    passed) and native's row with ``--compare native``."""
    rows, dofs = int(s["batch"]) * int(s["starts"]), int(s["dofs"])
    out = defaultdict(list)
    name = "native" if s["solver"] == "native" else (s.get("configuration") or {}).get("configuration")
    if name and (s.get("compare") or {}).get("gate_passed", True):
        out[name].append((rows, dofs, float(s["time_per_solve_s"]) * 1e3))
    if "native_ms" in s:
        out["native"].append((rows, dofs, float(s["native_ms"])))
    return costmodel.CostModel.device_class(str(s["device"]).startswith("cuda")), out


def check(model: costmodel.CostModel, maps) -> dict:
    """Predicted / measured ms of every row of ``maps`` the model predicts: per device class (``classes``: per
    configuration and overall) and over all rows, ``n``, ``median_ratio`` and ``worst_ratio`` (the ratio
    farthest from 1, either way); ``per_config`` and ``overall`` pool the classes; the rows."""
    rows = []
    for path in maps:
        dc, per_config = samples_of(path)
        for name, samples in per_config.items():
            for n_rows, dofs, ms in samples:
                pred = model.predict_ms(name, n_rows, dofs, cuda=dc == "cuda")
                if pred is not None:
                    rows.append({"device_class": dc, "config": name, "rows": n_rows, "dofs": dofs, "ms": ms, "predicted_ms": pred,
                                 "ratio": pred / ms, "source": _relative(path)})

    def summary(rs):
        ratios = [r["ratio"] for r in rs]
        return {"n": len(rs), "median_ratio": statistics.median(ratios), "worst_ratio": max(ratios, key=lambda x: max(x, 1.0 / x))}

    def grouped(rs):
        return {name: summary([r for r in rs if r["config"] == name]) for name in sorted({r["config"] for r in rs})}

    classes = {}
    for dc in sorted({r["device_class"] for r in rows}):
        mine = [r for r in rows if r["device_class"] == dc]
        classes[dc] = {"overall": summary(mine), "per_config": grouped(mine)}
    return {"maps": [_relative(p) for p in maps], "overall": summary(rows) if rows else None, "per_config": grouped(rows),
            "classes": classes, "rows": rows}


def _relative(path: Path) -> str:
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def format_check(result: dict) -> str:
    """``check``'s result as the lines ``--check`` prints: per device class, each configuration and all."""
    lines = []
    for dc, c in result["classes"].items():
        for name, v in [*c["per_config"].items(), ("all", c["overall"])]:
            lines.append(f"{dc:5} {name:34} {v['n']:4} rows  predicted/measured median {v['median_ratio']:.3f}  worst {v['worst_ratio']:.3f}")
    return "\n".join(lines)


def fit_maps(maps) -> costmodel.CostModel:
    """The model of ``maps``: per device class and configuration, the fit of the class's form (printed)."""
    pooled: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for path in maps:
        dc, per_config = samples_of(path)
        for name, rows in per_config.items():
            pooled[dc][name].extend(rows)
    fits = {}
    for dc, per_config in sorted(pooled.items()):
        fits[dc] = {}
        for name, rows in sorted(per_config.items()):
            if len(rows) < MIN_ROWS:
                print(f"{dc:5} {name:36} skipped: {len(rows)} measurement(s)")
                continue
            f = costmodel.fit(rows, form=costmodel.FORM_OF_CLASS[dc])
            fits[dc][name] = f
            print(f"{dc:5} {name:36} {f.n_rows:4} rows, {f.form}, rms of log(ms) {f.rms_log:.3f}")
    return costmodel.CostModel(fits, tuple(_relative(p) for p in maps))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("maps", nargs="*", type=Path, default=[p for p in DEFAULT_MAPS if p.is_file()])
    parser.add_argument("--out", type=Path, default=costmodel.MODEL_FILE)
    parser.add_argument("--check", nargs="*", type=Path, default=None, metavar="MAP",
                        help="compare the model's predictions with these maps or ik records (none: the default maps and CPU_RUNS)")
    parser.add_argument("--model", type=Path, default=costmodel.MODEL_FILE, help="with --check: the model file")
    parser.add_argument("--check-out", type=Path, default=None, metavar="JSON", help="with --check: write the comparison here")
    args = parser.parse_args(argv)
    if args.check is not None:
        model = costmodel.CostModel.from_dict(json.loads(args.model.read_text()))
        result = check(model, args.check or [*args.maps, *sorted(CPU_RUNS.glob("*.json"))])
        print(format_check(result))
        if args.check_out:
            write_json(args.check_out, result)
        return 0
    model = fit_maps(args.maps)
    write_json(args.out, model.as_dict())
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
