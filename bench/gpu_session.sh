#!/bin/bash
# One GPU-machine session in a few calls (see bench/README.md, "A GPU session"): compile everything in
# parallel on the machine's cores, untimed; then time one quiet process at a time; pack every output
# into one archive under $OUT (the machine returns at most 8 files).
#
#   bash bench/gpu_session.sh setup                      # after the kit: the wheel installed, caches unpacked (bench/device_layout.sh)
#   bash bench/gpu_session.sh parallel LIMIT NAME=CMD ...   # every CMD at once, each under `timeout LIMIT`, log /tmp/res/job-NAME.log
#   bash bench/gpu_session.sh timed LIMIT NAME CMD ...   # one CMD alone under `timeout LIMIT`, log /tmp/res/NAME.log
#   bash bench/gpu_session.sh tests LIMIT [pytest args]  # the device tests (-m device) on cuda, JUnit + log + summary in /tmp/res
#   bash bench/gpu_session.sh sanitize LIMIT NAME TOOL [pytest args]  # pytest under compute-sanitizer --tool TOOL (memcheck, racecheck)
#   bash bench/gpu_session.sh pack NAME                  # /tmp/res -> $OUT/NAME.tgz (results of the whole session so far)
#
# Commands run from the checkout's root with the package from the carried wheel; results go under
# /tmp/res (bench scripts: --out /tmp/res/NAME). /tmp/res and Warp's kernel cache (/tmp/wc) stay while the
# machine stays warm, so later calls load what earlier ones compiled. A CMD's own time limit (--time-limit)
# only stops new cells: the `timeout` here is what bounds a call; keep LIMIT well inside the call's.
set -u
RES=/tmp/res
mkdir -p "$RES"
action=${1:?usage: see the head of bench/gpu_session.sh}
shift

layout() {
  # the carried wheel installed once per machine (a later call that carries none, or the same one, reuses it)
  local wheels=(.gpu/newton_branch-*.whl) stamp=""
  [ -f "${wheels[0]}" ] && stamp=$(sha256sum "${wheels[0]}" | cut -c1-16)
  if [ ! -f /tmp/nb/.stamp ] || { [ -n "$stamp" ] && [ "$(cat /tmp/nb/.stamp)" != "$stamp" ]; }; then
    # shellcheck disable=SC1091
    source bench/device_layout.sh >/dev/null || exit 3
    echo "$stamp" > /tmp/nb/.stamp
  fi
  export PYTHONPATH=/tmp/site:/tmp/nb PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/wc
  [ -d .pyroki/src ] && export PYTHONPATH=$PYTHONPATH:$PWD/.pyroki/src/pyroki_src/src:$PWD/.pyroki/src/jaxls_src/src
  return 0
}

test_copy() {  # DIR: a copy of the tests, run there so that the checkout's sources do not shadow the wheel
  rm -rf "$1" && mkdir -p "$1" && cp -r tests bench examples pyproject.toml "$1"/
}

summary() {  # NAME RC SECONDS: one line per job, and the last lines of its log without Warp's module loads
  echo "== $1: exit $2 after $3 s"
  grep -v "Warning\|^Module \|^\s*$" "$RES/$1.log" | tail -n 6
}

case "$action" in
  setup)
    t0=$(date +%s)
    layout
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$RES/gpu.txt"
    # from /tmp: the checkout's own newton_branch/ would shadow the installed wheel for `python -c`
    (cd /tmp && python3 -c "import warp as wp, newton, newton_branch; print('warp', wp.__version__, 'newton', newton.__version__, 'newton_branch', newton_branch.__version__, newton_branch.__file__)") 2>&1 | tail -n 1 | tee -a "$RES/gpu.txt"
    echo "setup in $(( $(date +%s) - t0 )) s"
    ;;
  parallel)
    limit=$1; shift
    layout
    declare -A start pid
    for job in "$@"; do
      name=${job%%=*}; cmd=${job#*=}
      start[$name]=$(date +%s)
      ( timeout -s INT -k 20 "$limit" bash -c "$cmd" > "$RES/job-$name.log" 2>&1; echo $? > "$RES/job-$name.rc" ) &
      pid[$name]=$!
    done
    for name in "${!pid[@]}"; do wait "${pid[$name]}"; done
    for job in "$@"; do name=${job%%=*}; summary "job-$name" "$(cat "$RES/job-$name.rc")" "$(( $(date +%s) - start[$name] ))"; done
    ;;
  timed)
    limit=$1; name=$2; shift 2
    layout
    t0=$(date +%s)
    timeout -s INT -k 20 "$limit" "$@" > "$RES/$name.log" 2>&1
    rc=$?
    echo $rc > "$RES/$name.rc"
    summary "$name" "$rc" "$(( $(date +%s) - t0 ))"
    ;;
  tests)
    limit=$1; shift
    layout
    test_copy /tmp/nbtests
    card=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -n 1)
    t0=$(date +%s)
    (cd /tmp/nbtests && NEWTON_BRANCH_TEST_DEVICE=cuda NEWTON_BRANCH_HYPOTHESIS=ci NEWTON_BRANCH_TEST_SEED=${NEWTON_BRANCH_TEST_SEED:-1} \
      timeout -s INT -k 30 "$limit" python -m pytest -p no:cacheprovider -q -m device --dist loadgroup --junitxml="$RES/tests-cuda.xml" --durations=15 "$@" \
      > "$RES/tests-cuda.log" 2>&1)
    rc=$?
    echo $rc > "$RES/tests-cuda.rc"
    python bench/summarize_tests.py "$RES/tests-cuda.xml" "$RES/tests-cuda.log" --card "$card" > "$RES/tests-cuda.md" 2>&1
    summary tests-cuda "$rc" "$(( $(date +%s) - t0 ))"
    head -n 12 "$RES/tests-cuda.md"
    ;;
  sanitize)
    limit=$1; name=$2; tool=$3; shift 3
    layout
    test_copy "/tmp/nbtests-$name"
    t0=$(date +%s)
    (cd "/tmp/nbtests-$name" && NEWTON_BRANCH_TEST_DEVICE=cuda NEWTON_BRANCH_HYPOTHESIS=ci NEWTON_BRANCH_TEST_SEED=${NEWTON_BRANCH_TEST_SEED:-1} \
      timeout -s INT -k 30 "$limit" compute-sanitizer --tool "$tool" --error-exitcode 9 --print-limit 50 \
      python -m pytest -p no:cacheprovider -q -p no:xdist --junitxml="$RES/$name.xml" "$@" > "$RES/$name.log" 2>&1)
    rc=$?
    echo $rc > "$RES/$name.rc"
    summary "$name" "$rc" "$(( $(date +%s) - t0 ))"
    grep -E "ERROR SUMMARY|RACECHECK SUMMARY|LEAK SUMMARY" "$RES/$name.log" | tail -n 3
    ;;
  pack)
    tar czf "$OUT/${1:?pack NAME}.tgz" -C "$RES" . && ls -la "$OUT"
    ;;
  *)
    echo "unknown action '$action': setup, parallel, timed, tests, sanitize or pack (see the head of bench/gpu_session.sh)"; exit 2
    ;;
esac
