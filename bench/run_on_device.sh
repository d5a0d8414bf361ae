#!/bin/bash
# bench/ik.py on the GPU machine, after the kit's install-on-device.sh (see bench/README.md, "prebuild.py").
#   bash bench/run_on_device.sh OUTNAME TIME_LIMIT_S [bench/ik.py args ...]
#   BENCH_SCRIPT=solve_map.py bash bench/run_on_device.sh OUTNAME TIME_LIMIT_S [bench/solve_map.py args ...]
# Carries: every .gpu/kc-*.tgz (kernel caches from bench/prebuild.py) is unpacked for WARP_CACHE_PATH;
# the code comes from .gpu/src (a `git archive HEAD newton_branch adapters bench` snapshot, so edits in
# the working tree during the call do not travel) or, without it, from the checkout.
set -o pipefail
name=$1; limit=$2; shift 2
src=.gpu/src; [ -d "$src" ] || src=.
source bench/device_layout.sh "$src"
script=${BENCH_SCRIPT:-ik.py}  # BENCH_SCRIPT=solve_map.py runs the configuration map instead
timeout $((limit + 60)) python "$src/bench/$script" --robots-dir .robots --time-limit "$limit" --out "$OUT/$name" "$@" 2>&1 \
  | grep -v Warning | tail -150
