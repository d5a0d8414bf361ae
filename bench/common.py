"""What every benchmark shares: the machine record, JSON writing, the plot backend and merging of split runs.

Every benchmark writes ``<name>.json`` (with the ``machine`` record of ``machine_info``) and a PNG under
``--out``; a sweep too long for one call runs in parts that ``--merge`` joins (``read_parts``,
``require_one_machine``, ``latest_rows``).
"""

from __future__ import annotations

import datetime
import importlib.metadata
import importlib.util
import json
import os
import platform
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results"


def log(msg: str) -> None:
    """Print one progress line now (a benchmark's log is read while it runs)."""
    print(msg, flush=True)


def _cpu_name() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return cpu


def machine_info(device=None, packages: dict[str, str] | None = None) -> dict:
    """The ``machine`` record of a benchmark's JSON.

    Args:
        device: a Warp device or its name; ``None`` or ``"cpu"`` records the CPU without initialising Warp.
        packages: ``{key: distribution}`` of further versions to record under ``versions`` where installed
            (``bench/ik.py``: torch and pytorch_kinematics).

    Returns:
        ``date`` (UTC, ISO), ``device``, ``gpu`` (name or None), ``driver`` (None on the CPU), ``cpu``,
        ``cores``, ``platform``, ``python``, ``versions`` (newton_branch, warp, newton and ``packages``);
        on CUDA also ``sm``, ``sm_count`` and ``nvidia_smi`` (name, driver, memory).
    """
    import warp as wp

    import newton_branch

    d = None if device is None or str(device) == "cpu" else wp.get_device(device)
    cuda = d is not None and d.is_cuda
    info = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "device": "cpu" if d is None else str(d),
        "gpu": d.name if cuda else None,
        "driver": None,
        "cpu": _cpu_name(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "versions": {"newton_branch": newton_branch.__version__, "warp": wp.config.version},
    }
    for name, dist in {"newton": "newton", **(packages or {})}.items():
        try:
            info["versions"][name] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    if cuda:
        info["sm"] = d.arch
        info["sm_count"] = getattr(d, "sm_count", None)
        try:
            out = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version,memory.total", "--format=csv,noheader"],
                                 capture_output=True, text=True, timeout=20).stdout.strip()
            info["nvidia_smi"] = out
            info["driver"] = out.split(",")[1].strip() if "," in out else None
        except (OSError, subprocess.SubprocessError):
            pass
    return info


def card_folder(gpu: str | None) -> str:
    """``bench/results/<folder>`` of a GPU name: ``h100``, ``h200`` for those cards, ``cpu`` for none, else
    the name in lower case with dashes."""
    if not gpu:
        return "cpu"
    for card in ("H100", "H200"):
        if card in gpu:
            return card.lower()
    return gpu.lower().replace(" ", "-")


def write_json(path: Path, data: dict, indent: int = 1) -> Path:
    """Write ``data`` as JSON (and a final newline) to ``path``, creating its folder; returns ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data, indent=indent) + "\n")
    return path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display); raises ImportError without the bench extra."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path, dpi: int) -> None:
    """Lay out, write as PNG at ``dpi`` and close ``fig``."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)


def read_parts(paths) -> list[dict]:
    """The JSON results at ``paths``, in order."""
    return [json.loads(Path(p).read_text()) for p in paths]


def require_one_machine(parts: list[dict], keys=("gpu", "driver")) -> None:
    """Raise ``SystemExit`` naming the machines where ``parts`` differ in the machine record's ``keys``:
    timings of different machines are never joined."""
    machines = {tuple(d["machine"].get(k) for k in keys) for d in parts}
    if len(machines) > 1:
        raise SystemExit(f"--merge: the files come from different machines {sorted(map(str, machines))}; merge one machine's runs")


def latest_rows(parts: list[dict], key) -> dict:
    """``{key(row): row}`` over the ``rows`` of every part: a row measured again in a later part replaces
    the earlier one (in the earlier one's place)."""
    rows = {}
    for d in parts:
        for r in d["rows"]:
            rows[key(r)] = r
    return rows


def load_script(path):
    """Import a file of the checkout that is no package module (``examples/g1_obstacle.py``) by its path
    (relative to the checkout's root, or absolute)."""
    path = ROOT / path
    spec = importlib.util.spec_from_file_location(f"script_{path.parent.name}_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def profile_activities(results, top: int = 12, repeats: int = 1) -> dict:
    """Warp's CUDA activity records (``wp.timing_end()``: ``name``, ``filter``, ``elapsed`` ms) summed by
    name, the largest first, and divided by ``repeats`` (the recorded run repeated one unit that often).

    Returns:
        ``launches`` (kernel launches, Warp's built-in ones included), ``kernel_ms``, ``memcpy`` / ``memset``
        (count and ms: copies in a step are host traffic or buffer clears), and ``kernels``: the ``top`` names
        by GPU time, each ``kernel``, ``calls``, ``ms`` and ``share`` of the profile's total GPU time.
    """
    import warp as wp

    per, kinds = {}, {"kernel": [0, 0.0], "memcpy": [0, 0.0], "memset": [0, 0.0]}
    for r in results:
        kind = "memcpy" if r.filter == wp.TIMING_MEMCPY else "memset" if r.filter == wp.TIMING_MEMSET else "kernel"
        kinds[kind][0] += 1 / repeats
        kinds[kind][1] += r.elapsed / repeats
        name = r.name.removeprefix("forward kernel ")
        calls, total = per.get(name, (0, 0.0))
        per[name] = (calls + 1 / repeats, total + r.elapsed / repeats)
    total = sum(t for _, t in per.values()) or 1.0
    entries = sorted(({"kernel": k, "calls": c, "ms": t, "share": t / total} for k, (c, t) in per.items()), key=lambda e: -e["ms"])
    return {"launches": kinds["kernel"][0], "kernel_ms": kinds["kernel"][1],
            "memcpy": {"count": kinds["memcpy"][0], "ms": kinds["memcpy"][1]},
            "memset": {"count": kinds["memset"][0], "ms": kinds["memset"][1]}, "kernels": entries[:top]}


def kernel_profile(run, device, top: int = 12, repeats: int = 1) -> dict:
    """GPU time per kernel of one eager ``run()`` on a CUDA ``device`` (Warp's CUDA activity timing:
    kernels, Warp's built-in kernels, copies and clears), as ``profile_activities`` (per unit where ``run``
    repeats one ``repeats`` times). Eager launches: the sum is not a graph replay's time, but the shares and
    counts are the replay's."""
    import warp as wp

    wp.synchronize_device(device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL | wp.TIMING_KERNEL_BUILTIN | wp.TIMING_MEMCPY | wp.TIMING_MEMSET)
    run()
    return profile_activities(wp.timing_end(), top, repeats)


def profile_line(profile: dict, n: int = 6) -> str:
    """One log line of a ``kernel_profile``: counts, then the ``n`` largest kernels."""
    return (f"{profile['launches']:g} launches, {profile['memcpy']['count']:g} copies, {profile['memset']['count']:g} clears, "
            f"{profile['kernel_ms']:.3f} ms of kernels; "
            + ", ".join(f"{e['kernel']} x{e['calls']:g} {e['ms']:.3f} ({e['share']:.0%})" for e in profile["kernels"][:n]))


def profile_markdown(profile: dict, title: str) -> str:
    """A ``kernel_profile`` as a Markdown table (bench/README.md's before/after profiles)."""
    lines = [f"**{title}**: {profile['launches']:g} launches, {profile['memcpy']['count']:g} copies, {profile['memset']['count']:g} clears, "
             f"{profile['kernel_ms']:.3f} ms of kernels", "", "| kernel | calls | ms | share |", "|---|---|---|---|"]
    lines += [f"| `{e['kernel']}` | {e['calls']:g} | {e['ms']:.3f} | {e['share']:.1%} |" for e in profile["kernels"]]
    return "\n".join(lines)
