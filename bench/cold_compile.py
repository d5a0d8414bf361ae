"""Cold compile of each IK configuration beside native's first call, per robot, from ``bench/ik.py`` runs
made on a cold Warp kernel cache (one run per robot at B = 1, e.g. ``bash bench/gpu.sh compile LIMIT ik``), and
of the configurations ``auto`` chose in a sweep (``--chosen``: a ``bench/ik.py`` map with ``auto`` rows).

    python bench/cold_compile.py COLD_MAP.json [...] [--chosen SWEEP.json] --out DIR

Seconds are construction plus the first eager solve (``compile_s + first_call_s``) of the row that found
the cache cold; native's compile at its first launch, so its first call holds it. Writes
``cold_compile.json`` (per robot: native's seconds, each configuration's, their ratio to native's, and
whether every configuration ``auto`` chose compiled in at most native's time) and ``cold_compile.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import log, pyplot, save_figure, write_json


def cold_seconds(row: dict) -> float | None:
    """Construction plus first call of a row that compiled (``compile_state`` cold), else ``None``."""
    if row.get("error") or row.get("compile_state") != "cold":
        return None
    return float(row.get("compile_s", 0.0)) + float(row.get("first_call_s", 0.0))


def table(cold_maps: list[dict], chosen: dict | None = None) -> dict:
    """``{robot: {native_s, configs: {name: {seconds, over_native}}, chosen: [names], chosen_within_native}}``
    from cold runs (the first cold row of each robot and configuration) and the ``auto`` rows of ``chosen``."""
    out: dict = {}
    for data in cold_maps:
        for row in data.get("rows", []):
            s = cold_seconds(row)
            if s is None:
                continue
            entry = out.setdefault(row["robot"], {"native_s": None, "configs": {}})
            if row["solver"] == "native":
                entry["native_s"] = entry["native_s"] if entry["native_s"] is not None else s
            elif row["solver"] == "branch" and row["config"] != "auto":
                entry["configs"].setdefault(row["config"], {"seconds": s})
    for entry in out.values():
        for c in entry["configs"].values():
            c["over_native"] = c["seconds"] / entry["native_s"] if entry["native_s"] else None
    if chosen is not None:
        for row in chosen.get("rows", []):
            if row.get("config") != "auto" or row.get("error") or row["robot"] not in out:
                continue
            name = (row.get("configuration") or {}).get("configuration")
            entry = out[row["robot"]]
            if name and name not in entry.setdefault("chosen", []):
                entry["chosen"].append(name)
        for entry in out.values():
            if "chosen" in entry:
                known = [entry["configs"].get(n, {}).get("over_native") for n in entry["chosen"]]
                entry["chosen_within_native"] = all(r is not None and r <= 1.0 for r in known)
    return out


def plot(result: dict, path: Path) -> None:
    plt = pyplot()
    robots = list(result["robots"])
    names = sorted({n for r in robots for n in result["robots"][r]["configs"]})
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(robots)), 4))
    width = 0.8 / (len(names) + 1)
    for k, label in enumerate(["native"] + names):
        ys = [result["robots"][r]["native_s"] if label == "native" else result["robots"][r]["configs"].get(label, {}).get("seconds")
              for r in robots]
        xs = [i + k * width for i in range(len(robots))]
        ax.bar([x for x, y in zip(xs, ys) if y is not None], [y for y in ys if y is not None], width, label=label)
    ax.set_xticks([i + 0.4 - width / 2 for i in range(len(robots))], robots)
    ax.set_ylabel("cold construction + first call [s]")
    ax.set_title(f"Cold compile beside native's first call ({result.get('gpu') or 'CPU'})")
    ax.legend(fontsize=7)
    save_figure(fig, path, 120)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("maps", nargs="+", type=Path, help="bench/ik.py runs on a cold kernel cache")
    parser.add_argument("--chosen", type=Path, default=None, help="a bench/ik.py map with auto rows: what auto chose")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    maps = [json.loads(p.read_text()) for p in args.maps]
    chosen = json.loads(args.chosen.read_text()) if args.chosen else None
    machine = maps[0].get("machine", {})
    result = {"benchmark": "cold_compile", "gpu": machine.get("gpu"), "machine": machine, "sources": [str(p) for p in args.maps],
              "chosen_from": str(args.chosen) if args.chosen else None, "robots": table(maps, chosen)}
    write_json(args.out / "cold_compile.json", result)
    plot(result, args.out / "cold_compile.png")
    for robot, e in result["robots"].items():
        parts = ", ".join(f"{n} {c['seconds']:.1f} s ({c['over_native']:.2f}x)" for n, c in e["configs"].items() if c["over_native"] is not None)
        log(f"{robot:9s} native {e['native_s'] or float('nan'):.1f} s; {parts}; auto chose {e.get('chosen')} "
            f"within native's: {e.get('chosen_within_native')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
