"""The first solve on a cold kernel cache: ``newton-branch ik ROBOT --json`` (``compile="background"``) beside
``newton-branch ik ROBOT --json --solver native`` (native's first call), per robot, every process at once and
each on a fresh kernel cache of its own (nothing compiled is shared between them).

    python bench/first_solve.py --robots ur10 fr3 allegro anymal g1 g1_hands h1 --out DIR [--batch B] [--device cuda:0]

Writes ``DIR/first_solve.json`` (machine, the commands, per robot: branch's ``first_solve_s``, ``configurations``
``{first, final}``, ``background_compile_s``, how the final configuration was chosen, native's ``first_solve_s``,
their ratio) and ``DIR/first_solve.md`` (the table); each command's output goes to ``DIR/logs/``. A command
that fails or runs past ``--timeout`` is a row with its error and what its progress lines say (``from_log``).
Exit 1 unless every robot's first solve came within ``--max-ratio`` (a quarter) of native's first call and the
final configuration is ``auto``'s choice.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python bench/NAME.py): the checkout's root makes ``bench`` a package
    sys.path.append(str(Path(__file__).resolve().parents[1]))

from bench.common import log, machine_info, write_json

ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")
CHOSEN = ("tuned", "cost model", "rule")  # the sources of auto's choice (tuning.choose)


def command(robot: str, solver: str, args) -> list[str]:
    """``newton-branch ik ROBOT --json`` for ``solver`` (``python -m newton_branch.apps.cli``: no script on PATH needed)."""
    words = [sys.executable, "-m", "newton_branch.apps.cli", "ik", robot, "--json", "--solver", solver]
    words += ["--batch", str(args.batch)] if args.batch is not None else []
    words += ["--device", args.device] if args.device is not None else []
    return words


def launch(robot: str, solver: str, args, caches: Path, logs: Path) -> dict:
    """Start one command on a fresh kernel cache (``WARP_CACHE_PATH``); its record: process, paths, start."""
    cache = Path(tempfile.mkdtemp(prefix=f"{robot}-{solver}-", dir=caches))
    out, err = logs / f"{robot}-{solver}.json", logs / f"{robot}-{solver}.log"
    env = {k: v for k, v in os.environ.items() if k != "NEWTON_BRANCH_COMPILE"}
    env["WARP_CACHE_PATH"] = str(cache)
    words = command(robot, solver, args)
    with open(out, "w") as o, open(err, "w") as e:
        # not from the checkout's root: `python -m` would import its newton_branch/ before an installed wheel's
        process = subprocess.Popen(words, stdout=o, stderr=e, env=env, cwd=logs, start_new_session=True)  # its compiling process too
    return {"robot": robot, "solver": solver, "process": process, "out": out, "log": err, "cache": str(cache), "started": time.time(),
            "command": " ".join(words[1:])}


def finish(job: dict, deadline: float) -> dict:
    """Wait for ``job`` until ``deadline`` (``time.time()``), then its JSON summary, or ``{"error": ...}`` with what
    its progress lines say (``from_log``) when it timed out or failed after its first solution."""
    try:
        code = job["process"].wait(max(deadline - time.time(), 0.0))
    except subprocess.TimeoutExpired:
        os.killpg(job["process"].pid, signal.SIGKILL)  # the command and the process compiling for it
        job["process"].wait()
        ran = time.time() - job["started"]
        return {"error": f"timed out after {ran:.0f} s", "ran_s": ran, **from_log(Path(job["log"]).read_text())}
    if code != 0:
        text = Path(job["log"]).read_text()
        return {"error": f"exit {code}: {text[-600:].strip()}", **from_log(text)}
    return json.loads(Path(job["out"]).read_text())


def from_log(text: str) -> dict:
    """What a command's progress lines (``[  T s] ...``, seconds since its start) say of its first solution: the
    ``first_solve_s`` its solve line ended at, the ``configurations`` its background-compile line names and, once
    that line says so, ``background_compile_s``; ``{}`` where it never solved."""
    solved = re.search(r"^\[\s*([\d.]+) s\] compiling the \w+ solver and solving once .*: done in", text, re.M)
    if solved is None:
        return {}
    out = {"first_solve_s": float(solved.group(1)), "from_log": True}
    pending = re.search(r"compiling the fast kernels \((\S+)\) in another process; solving meanwhile runs (\S+) ", text)
    if pending:
        out["configurations"] = {"first": pending.group(2), "final": None}
        landed = re.search(re.escape(pending.group(1)) + r" compiled in another process in ([\d.]+) s", text)
        if landed:
            out["configurations"]["final"], out["background_compile_s"] = pending.group(1), float(landed.group(1))
    return out


def row(robot: str, branch: dict, native: dict, max_ratio: float) -> dict:
    """One robot's row: branch's first solve and configurations, native's first call, their ratio and the verdict."""
    out = {"robot": robot, "branch_error": branch.get("error"), "native_error": native.get("error")}
    if "error" in branch and "first_solve_s" in branch:  # the progress lines of a command cut short
        out.update(first_solve_s=branch["first_solve_s"], configurations=branch.get("configurations"),
                   background_compile_s=branch.get("background_compile_s"), from_log=True)
    if "error" not in branch:
        chosen = branch.get("configuration") or {}
        out.update(first_solve_s=branch["first_solve_s"], configurations=branch["configurations"],
                   background_compile_s=branch["background_compile_s"], final_source=chosen.get("source"), final_why=chosen.get("why"),
                   time_per_solve_s=branch["time_per_solve_s"], device_name=branch["device_name"], dofs=branch["dofs"], batch=branch["batch"])
    if "first_solve_s" in native:
        out["native_first_solve_s"] = native["first_solve_s"]
    elif "ran_s" in native:  # native had not solved when it was stopped: its first call takes longer than that
        out["native_first_solve_s_min"] = native["ran_s"]
    native_s = out.get("native_first_solve_s", out.get("native_first_solve_s_min"))
    final = (out.get("configurations") or {}).get("final")
    # auto's choice: the JSON says how the final configuration was chosen; a log names it only once it has landed
    chosen = out.get("final_source") in CHOSEN if not out.get("from_log") else final is not None
    if "first_solve_s" in out and native_s:
        out["ratio"] = out["first_solve_s"] / native_s  # at most this where native never solved
        out["passed"] = out["ratio"] <= max_ratio and chosen
    else:
        out["passed"] = False
    return out


def _s(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def table(rows: list[dict]) -> str:
    """The markdown table: first solve (and its configuration), final configuration, background compile, native."""
    lines = ["| robot | first solve [s] | first configuration | final configuration | background compile [s] | native first call [s] | first / native |",
             "|---|---:|---|---|---:|---:|---:|"]
    for r in rows:
        conf = r.get("configurations") or {}
        ratio = f"{r['ratio']:.2f}" if "ratio" in r else (r.get("branch_error") or r.get("native_error") or "-")[:60]
        native = _s(r.get("native_first_solve_s")) if "native_first_solve_s_min" not in r else f"> {r['native_first_solve_s_min']:.0f}"
        lines.append(f"| {r['robot']} | {_s(r.get('first_solve_s'))} | {conf.get('first') or '-'} | {conf.get('final') or '-'} | "
                     f"{_s(r.get('background_compile_s'))} | {native} | {ratio} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), help=f"shipped robots (default: {' '.join(ROBOTS)})")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--batch", type=int, default=None, help="problems per solve (default: the ik command's)")
    parser.add_argument("--device", default=None, help="Warp device (default: the ik command's, cuda:0 when present)")
    parser.add_argument("--timeout", type=float, default=540.0,
                        help="seconds for all the commands together (default 540: one call of the GPU machine, 600 s, with set-up)")
    parser.add_argument("--max-ratio", type=float, default=0.25, help="the first solve within this fraction of native's first call")
    args = parser.parse_args(argv)
    logs, caches = args.out / "logs", args.out / "caches"
    logs.mkdir(parents=True, exist_ok=True)
    caches.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    jobs = [launch(r, s, args, caches, logs) for r in args.robots for s in ("branch", "native")]  # all at once, beside each other
    log(f"{len(jobs)} commands started, each on a fresh kernel cache under {caches}")
    deadline = t0 + args.timeout
    results = {(j["robot"], j["solver"]): finish(j, deadline) for j in jobs}
    rows = [row(r, results[r, "branch"], results[r, "native"], args.max_ratio) for r in args.robots]
    result = {"benchmark": "first_solve", "machine": machine_info(args.device or ("cuda:0" if _cuda() else "cpu")),
              "commands": sorted({j["command"] for j in jobs}), "max_ratio": args.max_ratio, "elapsed_s": time.time() - t0, "rows": rows}
    write_json(args.out / "first_solve.json", result)
    (args.out / "first_solve.md").write_text(table(rows))
    print(table(rows), end="")
    failed = [r["robot"] for r in rows if not r["passed"]]
    log(f"wrote {args.out / 'first_solve.json'} and first_solve.md; " + (f"FAILED: {', '.join(failed)}" if failed else "every robot passed"))
    return 1 if failed else 0


def _cuda() -> bool:
    import warp as wp

    return wp.is_cuda_available()


if __name__ == "__main__":
    sys.exit(main())
