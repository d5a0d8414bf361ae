#!/bin/bash
# bench/ik.py on the GPU machine, after the kit's install-on-device.sh (see bench/README.md, "prebuild.py").
#   bash bench/run_on_device.sh OUTNAME TIME_LIMIT_S [bench/ik.py args ...]
#   BENCH_SCRIPT=solve_map.py bash bench/run_on_device.sh OUTNAME TIME_LIMIT_S [bench/solve_map.py args ...]
#   BENCH_SCRIPT=trajectory.py bash bench/run_on_device.sh OUTNAME TIME_LIMIT_S [bench/trajectory.py args ...]
# Carries: the package as the wheel .gpu/newton_branch-*.whl (built from HEAD here, so edits in the working
# tree during the call do not travel into the library) and every .gpu/kc-*.tgz (kernel caches from
# bench/prebuild.py), unpacked for WARP_CACHE_PATH (bench/device_layout.sh).
set -o pipefail
name=$1; limit=$2; shift 2
source bench/device_layout.sh
script=${BENCH_SCRIPT:-ik.py}  # BENCH_SCRIPT=solve_map.py runs the configuration map instead
timeout $((limit + 60)) python "bench/$script" --time-limit "$limit" --out "$OUT/$name" "$@" 2>&1 \
  | grep -v Warning | tail -150
