"""Fit the cost model (``newton_branch/tuning/costmodel.py``) to the committed IK benchmark maps.

    python bench/fit_cost_model.py [MAP.json ...] [--out newton_branch/tuning/cost_model.json]
    python bench/fit_cost_model.py --check MAP.json [...] [--model FILE] [--check-out FILE.json]

Default maps: the main map of every card (``bench/results/<gpu>/ik.json``) and the CPU map
(``bench/results/cpu-2core/ik-map/ik.json``). Rows used: branch and native rows whose gate passed (native
rows are the reference: always), with the robot's solved dofs from the map's ``robot_info`` and
``rows = B x starts``. One fit per device class (a map with a ``gpu`` is CUDA) and configuration name;
a configuration needs 3 measurements. Prints each fit's size and residual. ``--check``: the model's
predictions against the measured rows of the maps given (the same rows a fit would use), per configuration
and overall: the median and the worst of predicted / measured.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import RESULTS, ROOT, write_json
from newton_branch.tuning import costmodel

DEFAULT_MAPS = sorted(RESULTS.glob("*/ik.json")) + [RESULTS / "cpu-2core" / "ik-map" / "ik.json"]
MIN_ROWS = 3


def samples_of(path: Path) -> tuple[str, dict[str, list]]:
    """``(device_class, {config: [(rows, dofs, ms), ...]})`` of one benchmark map."""
    data = json.loads(path.read_text())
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


def check(model: costmodel.CostModel, maps) -> dict:
    """Predicted / measured ms of every row of ``maps`` the model predicts: per configuration and overall,
    ``n``, ``median_ratio`` and ``worst_ratio`` (the ratio farthest from 1, either way), and the rows."""
    import statistics

    rows = []
    for path in maps:
        dc, per_config = samples_of(path)
        for name, samples in per_config.items():
            for n_rows, dofs, ms in samples:
                pred = model.predict_ms(name, n_rows, dofs, cuda=dc == "cuda")
                if pred is not None:
                    rows.append({"config": name, "rows": n_rows, "dofs": dofs, "ms": ms, "predicted_ms": pred, "ratio": pred / ms})

    def summary(rs):
        ratios = [r["ratio"] for r in rs]
        return {"n": len(rs), "median_ratio": statistics.median(ratios), "worst_ratio": max(ratios, key=lambda x: max(x, 1.0 / x))}

    out = {"maps": [str(p) for p in maps], "overall": summary(rows) if rows else None, "rows": rows,
           "per_config": {name: summary([r for r in rows if r["config"] == name]) for name in sorted({r["config"] for r in rows})}}
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("maps", nargs="*", type=Path, default=[p for p in DEFAULT_MAPS if p.is_file()])
    parser.add_argument("--out", type=Path, default=costmodel.MODEL_FILE)
    parser.add_argument("--check", nargs="+", type=Path, default=None, metavar="MAP", help="compare the model's predictions with these maps")
    parser.add_argument("--model", type=Path, default=costmodel.MODEL_FILE, help="with --check: the model file")
    parser.add_argument("--check-out", type=Path, default=None, metavar="JSON", help="with --check: write the comparison here")
    args = parser.parse_args(argv)
    if args.check:
        model = costmodel.CostModel.from_dict(json.loads(args.model.read_text()))
        result = check(model, args.check)
        for name, c in result["per_config"].items():
            print(f"{name:36} {c['n']:4} rows  predicted/measured median {c['median_ratio']:.3f}  worst {c['worst_ratio']:.3f}")
        if result["overall"]:
            o = result["overall"]
            print(f"{'all':36} {o['n']:4} rows  predicted/measured median {o['median_ratio']:.3f}  worst {o['worst_ratio']:.3f}")
        if args.check_out:
            write_json(args.check_out, result)
        return 0
    pooled: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for path in args.maps:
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
            f = costmodel.fit(rows)
            fits[dc][name] = f
            print(f"{dc:5} {name:36} {f.n_rows:4} rows, rms of log(ms) {f.rms_log:.3f}")
    sources = [str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p) for p in args.maps]
    model = costmodel.CostModel(fits, tuple(sources))
    write_json(args.out, model.as_dict())
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
