#!/bin/bash
# The test suite on the GPU machine, after the kit's install-on-device.sh:
#   bash bench/test_on_device.sh TIME_LIMIT_S [pytest args ...]
# Runs tests/ with NEWTON_BRANCH_TEST_DEVICE=cuda (the solvers compile for and run on cuda:0) and the
# derandomized hypothesis profile (NEWTON_BRANCH_HYPOTHESIS=ci: its examples, and the modules they
# compile, are known in advance: bench/prebuild_tests.py compiles them here beforehand), against the package
# installed from the carried wheel (bench/device_layout.sh; the tests run from a copy in /tmp/nbtests so
# that the checkout's sources do not shadow it). The JUnit report goes to $OUT/tests-cuda.xml, the whole
# log (with Warp's module loads: compiled or cached, and their milliseconds) to $OUT/tests-cuda.log, and
# its tail to stdout. At the time limit pytest gets SIGINT, so the JUnit report of the tests run so far is still written.
set -o pipefail
limit=$1; shift
source bench/device_layout.sh
rm -rf /tmp/nbtests && mkdir -p /tmp/nbtests && cp -r tests pyproject.toml /tmp/nbtests/
cd /tmp/nbtests || exit 1
export NEWTON_BRANCH_TEST_DEVICE=cuda NEWTON_BRANCH_HYPOTHESIS=ci NEWTON_BRANCH_TEST_SEED=${NEWTON_BRANCH_TEST_SEED:-1}
timeout -s INT -k 30 "$limit" python -m pytest -p no:cacheprovider -q -s --junitxml="$OUT/tests-cuda.xml" --durations=15 "$@" 2>&1 \
  | tee "$OUT/tests-cuda.log" | grep -v "Warning\|^Module " | tail -60
