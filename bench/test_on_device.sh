#!/bin/bash
# The CPU test suite's oracle comparisons on the GPU machine, after the kit's install-on-device.sh:
#   bash bench/test_on_device.sh TIME_LIMIT_S [pytest args ...]
# Runs tests/ with NEWTON_BRANCH_TEST_DEVICE=cuda (the solvers compile for and run on cuda:0) and the
# robots carried in .robots; the installed layout (adapters as newton_branch.adapters) is built in
# /tmp/nb. The report goes to $OUT/tests-cuda.xml (JUnit) and the tail of the log to stdout.
set -o pipefail
limit=$1; shift
here=$PWD
source bench/device_layout.sh . && cp -r tests pyproject.toml /tmp/nb/
cd /tmp/nb || exit 1
export NEWTON_BRANCH_TEST_DEVICE=cuda NEWTON_BRANCH_ROBOTS="$here/.robots"
timeout "$limit" python -m pytest -p no:cacheprovider -q --junitxml="$OUT/tests-cuda.xml" --durations=15 "$@" 2>&1 \
  | grep -v Warning | tail -80
