#!/bin/bash
# bench/ik.py on the GPU machine, after the kit's install-on-device.sh (see bench/README.md, "prebuild.py").
#   bash bench/run_on_device.sh OUTNAME TIME_LIMIT_S [bench/ik.py args ...]
# Carries: every .gpu/kc-*.tgz (kernel caches from bench/prebuild.py) is unpacked for WARP_CACHE_PATH;
# the code comes from .gpu/src (a `git archive HEAD newton_branch adapters bench` snapshot, so edits in
# the working tree during the call do not travel) or, without it, from the checkout.
set -o pipefail
name=$1; limit=$2; shift 2
src=.gpu/src; [ -d "$src" ] || src=.
mkdir -p /tmp/wc/1.19.0
for t in .gpu/kc-*.tgz; do [ -f "$t" ] && tar xzf "$t" -C /tmp/wc/1.19.0; done
export WARP_CACHE_PATH=/tmp/wc
source bench/device_layout.sh "$src"
timeout $((limit + 60)) python "$src/bench/ik.py" --robots-dir .robots --time-limit "$limit" --out "$OUT/$name" "$@" 2>&1 \
  | grep -v Warning | tail -150
