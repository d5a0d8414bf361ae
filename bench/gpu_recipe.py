"""The GPU machine's recipe: what each action of ``bench/gpu.sh`` runs, as data.

``compile`` starts every job of the named groups at once (untimed, small batches: the modules the timed
actions load); ``ik``, ``contact`` and ``trajectory`` are one timed command each over their map.
``bench/gpu.sh`` asks this file for the commands, one ``NAME<TAB>CMD`` line each:

    python bench/gpu_recipe.py compile [GROUP ...]      # the compile jobs (default: every group)
    python bench/gpu_recipe.py ik LIMIT [ARG ...]       # the timed command; ARGs are appended (they override)

``tests/test_bench_gpu_recipe.py`` parses every command with its script's own argument parser.
"""

from __future__ import annotations

import argparse
import shlex
import sys

IK_ROBOTS = ("ur10", "fr3", "allegro", "anymal", "g1", "g1_hands", "h1")
IK_BATCHES = (1, 16, 256, 1024, 4096, 16384)
IK_CONFIGS = ("auto", "tree/serial+specialize", "tree/instance_blocks+specialize")
IK_SMALL = ("ur10", "fr3", "allegro", "anymal")  # one compile process each; the humanoids get one per configuration
CONTACT_SCENES = ("anymal", "cubes", "g1")
CONTACT_BATCHES = (1, 16, 256, 1024, 4096, 16384)
CONTACT_CONFIGS = ("dense/levels", "dense/serial+specialize", "tree/levels", "tree/serial+specialize", "tree/fused")
TRAJECTORY_ROBOTS = ("ur10", "fr3", "allegro", "g1", "h1")
TRAJECTORY_PROBLEMS = (1, 16, 256)
TRAJECTORY_FRAMES = (32, 128, 512)
TRAJECTORY_CONFIGS = ("cyclic/fused@128", "cyclic/cooperative@64", "chrono/fused@64")
GROUPS = ("ik", "contact", "trajectory")


def _join(words) -> str:
    return " ".join(shlex.quote(str(w)) for w in words)


def ik_jobs() -> list[tuple[str, str]]:
    """Per robot, native's and every IK configuration's modules at B = 1 (a humanoid's split three ways)."""
    jobs = []
    for r in IK_ROBOTS:
        if r in IK_SMALL:
            jobs.append((f"ik-{r}", _join(["python", "bench/ik.py", "--robots", r, "--batches", 1, "--configs", *IK_CONFIGS,
                                           "--warm", 1, "--timed", 3, "--out", f"/tmp/res/compile/ik-{r}"])))
            continue
        for i, c in enumerate(IK_CONFIGS):
            native = [] if i == 0 else ["--no-native"]  # native's modules compile once, in the first process
            jobs.append((f"ik-{r}-{i}", _join(["python", "bench/ik.py", "--robots", r, "--batches", 1, "--configs", c, *native,
                                               "--warm", 1, "--timed", 3, "--out", f"/tmp/res/compile/ik-{r}-{i}"])))
    return jobs


def contact_jobs() -> list[tuple[str, str]]:
    """Per scene and configuration, the contact modules at B = 1 (native's with each)."""
    return [(f"contact-{s}-{i}", _join(["python", "bench/contact.py", "--scenes", s, "--batches", 1, "--configs", c,
                                        "--out", f"/tmp/res/compile/contact-{s}-{i}"]))
            for s in CONTACT_SCENES for i, c in enumerate(CONTACT_CONFIGS)]


def trajectory_jobs() -> list[tuple[str, str]]:
    """Per robot and configuration, the trajectory modules at B = 1 and the smallest horizon of the map."""
    return [(f"trajectory-{r}-{i}", _join(["python", "bench/trajectory.py", "--robots", r, "--problems", 1,
                                           "--frames", TRAJECTORY_FRAMES[0], "--configs", c, "--out", f"/tmp/res/compile/trajectory-{r}-{i}"]))
            for r in TRAJECTORY_ROBOTS for i, c in enumerate(TRAJECTORY_CONFIGS)]


COMPILE = {"ik": ik_jobs, "contact": contact_jobs, "trajectory": trajectory_jobs}


def timed(action: str, limit: int) -> list[str]:
    """The one timed command of ACTION, its own time limit well inside the call's LIMIT."""
    inner = max(30, limit - 60)
    if action == "ik":
        return ["python", "bench/ik.py", "--robots", *IK_ROBOTS, "--batches", *IK_BATCHES, "--configs", *IK_CONFIGS,
                "--warm", 2, "--timed", 10, "--time-limit", inner, "--out", "/tmp/res/ik"]
    if action == "contact":
        return ["python", "bench/contact.py", "--scenes", *CONTACT_SCENES, "--batches", *CONTACT_BATCHES, "--configs", *CONTACT_CONFIGS,
                "--time-limit", inner, "--out", "/tmp/res/contact"]
    if action == "trajectory":
        return ["python", "bench/trajectory.py", "--robots", *TRAJECTORY_ROBOTS, "--problems", *TRAJECTORY_PROBLEMS,
                "--frames", *TRAJECTORY_FRAMES, "--configs", *TRAJECTORY_CONFIGS, "--time-limit", inner, "--out", "/tmp/res/trajectory"]
    raise ValueError(f"no timed command for action {action!r}: one of ik, contact, trajectory")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("action", choices=("compile", "ik", "contact", "trajectory"))
    p.add_argument("rest", nargs=argparse.REMAINDER, help="compile: the groups; a timed action: LIMIT, then arguments to append")
    a = p.parse_args(argv)
    if a.action == "compile":
        unknown = [g for g in a.rest if g not in COMPILE]
        if unknown:
            p.error(f"unknown compile group(s) {unknown}: choose from {list(COMPILE)}")
        for group in a.rest or GROUPS:
            for name, cmd in COMPILE[group]():
                print(f"{name}\t{cmd}")
        return 0
    if not a.rest or not a.rest[0].isdigit():
        p.error(f"{a.action}: LIMIT (seconds) comes first")
    print(f"{a.action}\t{_join(timed(a.action, int(a.rest[0])) + a.rest[1:])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
