"""One cold construction of ``IKOptimizerBranch`` for the H1 at B = 4, for tests/test_background_compile.py: run as
``python tests/background_h1.py MODE OUT.json [--seed S] [--plant] [--kill]`` in a process of its own with a
fresh ``WARP_CACHE_PATH`` (set by the caller), at Warp's default optimization level (what a user compiles).

Targets are forward kinematics of the nominal pose perturbed by up to SPREAD (0.15 rad) per joint (seeded); every step
solves them from the nominal pose (``reset()``, then 24 LM iterations). ``compile=MODE``; with ``background``
it steps until a step ran on the configuration that took over (or the compile failed, then two more). With
``--plant`` the compiling process gets a compiler flag clang rejects (a genuine compile error there); with
``--kill`` it is killed once its first module's build folder appears in the cache. Writes the seconds from the
start of construction to the first step's return, every step's configuration, ``joint_q`` and costs, the
compile report, the warnings, and for ``--kill`` the cache folders seen right after the kill.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
import warnings

import numpy as np

# [rad] per joint: a single 24-iteration LM start from the nominal pose (native's) solved at least 2 of the 4
# problems for each of 40 seeds; at 0.3 rad none of them for 1 seed in 20, and the gate needs a problem both solve
SPREAD = 0.15


def targets(model, robot, links, seed: int):
    """``(q0, positions, rotations)``: the nominal pose ``(4, n_coords)`` and FK targets of its seeded perturbation."""
    from newton_branch.adapters import ik

    rng = np.random.default_rng(seed)
    nominal = model.joint_q.numpy().astype(np.float32)
    q = np.tile(nominal, (4, 1))
    lo, hi = model.joint_limit_lower.numpy(), model.joint_limit_upper.numpy()
    coord = ik.dof_coordinates(model)
    for d in range(model.joint_dof_count):
        if hi[d] - lo[d] < 1e5:
            q[:, coord[d]] = np.clip(nominal[coord[d]] + rng.uniform(-SPREAD, SPREAD, 4), lo[d], hi[d])
    pose = ik.forward_kinematics(model, q)[:, [robot.body_index(link) for link in links]]
    return np.tile(nominal, (4, 1)), pose[..., :3].copy(), pose[..., 3:].copy()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("mode", choices=("wait", "background"))
    parser.add_argument("out")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plant", action="store_true")
    parser.add_argument("--kill", action="store_true")
    parser.add_argument("--limit", type=float, default=600.0, help="seconds to wait for the switch")
    args = parser.parse_args(argv)

    import warp as wp

    from newton_branch.adapters import ik
    from newton_branch.apps.problems import default_end_effectors
    from newton_branch.apps.robots import load_robot
    from newton_branch.runtime import background

    wp.init()
    if args.plant:  # clang refuses the flag: the other process's compile fails, this one's settings stay good
        real = background.warp_settings
        background.warp_settings = lambda: {**real(), "cpu_compiler_flags": "-mllvm=-no-such-option"}
    loaded = load_robot("h1", device="cpu")
    model, robot = loaded.model, loaded.articulation
    links = [robot.short_name(b) for b in default_end_effectors(robot)]
    q0, pos, rot = targets(model, robot, links, args.seed)
    objectives = ik.make_objectives(model, links, pos, rot)
    q_in = wp.array(q0, dtype=wp.float32, device="cpu")
    q_out = wp.zeros_like(q_in)
    out = {"mode": args.mode, "links": links, "q0": q0.tolist(), "positions": pos.tolist(), "rotations": rot.tolist(), "steps": []}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        opt = ik.IKOptimizerBranch(model, 4, objectives, jacobian_mode="analytic", compile=args.mode)
        out["construct_s"] = time.perf_counter() - t0
        staged = opt._staged
        if args.kill:
            out["killed"] = kill_mid_compile(staged)

        def step():
            opt.reset()
            opt.step(q_in, q_out, iterations=24)
            wp.synchronize_device("cpu")
            out["steps"].append({"t": time.perf_counter() - t0, "configuration": opt.configuration["configuration"],
                                 "q": q_out.numpy().tolist(), "costs": opt.costs.numpy().tolist(), "pending": opt.pending})

        step()
        out["first_step_s"] = out["steps"][0]["t"]
        extra = 0
        while args.mode == "background" and time.perf_counter() - t0 < args.limit:
            if out["steps"][-1]["configuration"] == staged.final.name and len(out["steps"]) > 1:
                break
            if staged.state == "failed":
                extra += 1
                if extra > 2:
                    break
            time.sleep(0.2)
            step()
    out["report"] = opt.report()["compile"]
    out["configuration"] = opt.configuration
    out["warnings"] = [{"category": w.category.__name__, "message": str(w.message)} for w in caught]
    with open(args.out, "w") as f:
        json.dump(out, f)
    return 0


def kill_mid_compile(staged, timeout: float = 300.0) -> dict:
    """Kill the compiling process once a build folder of it (``wp_*_p<pid>_t*``) is in the kernel cache; the
    cache folders right after (before anything cleans up) and the build folder seen."""
    job = staged.job
    mark = f"_p{job.process.pid}_t"
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < timeout and job.process.poll() is None:
        building = [e for e in os.listdir(job.cache_dir) if mark in e]
        if building:
            os.kill(job.process.pid, signal.SIGKILL)
            job.process.wait()
            return {"building": building, "after": sorted(os.listdir(job.cache_dir)), "pid": job.process.pid,
                    "cache_dir": job.cache_dir, "files": {e: sorted(os.listdir(os.path.join(job.cache_dir, e)))
                                                          for e in os.listdir(job.cache_dir) if e.startswith("wp_")}}
        time.sleep(0.01)
    return {"building": [], "exit": job.process.poll()}


if __name__ == "__main__":
    sys.exit(main())
