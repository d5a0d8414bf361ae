#!/bin/bash
# The tuned IK run on the GPU machine (issue "measured configuration choice"), after the kit's install-on-device.sh:
# newton-branch tune per robot (its candidates timed under the benchmark protocol and gated, winners into
# /tmp/tuning.json), then bench/ik.py's native and auto rows reading that cache. Writes under $OUT:
# tune-ROBOT.json (the tuner's record, --json), tune-ROBOT.log (its progress), tuning.json, ik-auto/ik.json.
#   bash bench/tune_on_device.sh TIME_LIMIT_S "B [B ...]" ROBOT [ROBOT ...]
#   TUNE_CANDIDATES="tree/fused+specialize@64 tree/levels" bash bench/tune_on_device.sh 400 "1 16 256" ur10 g1
# Kernels: bench/prebuild.py --robots R --configs <the candidates> --out .gpu/kc-R.tgz here, carried with the wheel.
# Then here: python bench/ik.py --merge ik-auto/ik.json --tuner-records tune-*.json --out bench/results/<gpu>/ik-tuned
set -o pipefail
limit=$1; batches=$2; shift 2
source bench/device_layout.sh
candidates=${TUNE_CANDIDATES:-"tree/serial+specialize tree/instance_blocks+specialize tree/fused+specialize@64 tree/fused+specialize@128 tree/levels tree/cooperative+specialize@64"}
share=$(( limit / ($# + 1) ))  # each robot's tuning, then the benchmark, an equal share of the time limit
for robot in "$@"; do
  # shellcheck disable=SC2086  # word splitting of the batch and candidate lists is meant
  timeout $((share + 30)) python -m newton_branch.apps.cli tune "$robot" --batch $batches --candidates $candidates \
    --cache /tmp/tuning.json --budget "$share" --json > "$OUT/tune-$robot.json" 2> "$OUT/tune-$robot.log"
  echo "$robot: tune exit $?"; grep -E "winner|pruned|no candidate" "$OUT/tune-$robot.log" | tail -n 8
done
cp /tmp/tuning.json "$OUT/tuning.json"
# shellcheck disable=SC2086
timeout $((share + 60)) python bench/ik.py --robots "$@" --batches $batches --configs auto --tuning-cache /tmp/tuning.json \
  --time-limit "$share" --out "$OUT/ik-auto" 2>&1 | grep -v Warning | tail -n 40
