#!/bin/bash
# The GPU machine's one script (bench/README.md, section `gpu.sh`): after the kit, install the carried wheel;
# compile every module the timed actions need in parallel processes, untimed; then time one quiet process
# per action; pack everything into one archive under $OUT (a call returns at most 8 files). What each action
# runs is the recipe, bench/gpu_recipe.py.
#
#   bash bench/gpu.sh setup                         # the carried wheel installed, the card recorded
#   bash bench/gpu.sh compile LIMIT [GROUP ...]     # the recipe's compile jobs (ik contact trajectory), all at once
#   bash bench/gpu.sh tests LIMIT [pytest args]     # every device test on cuda, workers sized to the card; JUnit, log, summary
#                                                   # (NB_TESTS_NAME: the outputs' base name, default tests-cuda)
#   bash bench/gpu.sh collect [pytest args]         # every device test collected on cuda in one process, none run
#   bash bench/gpu.sh ik|contact|trajectory LIMIT [ARG ...]  # the recipe's timed map, alone (ARGs appended: they override)
#   bash bench/gpu.sh sanitize LIMIT NAME TOOL [pytest args] # pytest under compute-sanitizer --tool TOOL (memcheck, racecheck)
#   bash bench/gpu.sh run LIMIT NAME CMD ...        # any one command alone, logged as NAME
#   bash bench/gpu.sh parallel LIMIT NAME=CMD ...   # any commands at once, each logged as job-NAME
#   bash bench/gpu.sh pack NAME                     # /tmp/res -> $OUT/NAME.tgz
#
# Commands run from the checkout's root against the carried wheel (.gpu/newton_branch-*.whl, installed into
# /tmp/nb after the kit's /tmp/site); results go under /tmp/res; Warp's kernel cache is /tmp/wc (any carried
# .gpu/kc-*.tgz, from bench/prebuild.py, unpacked into it). Both stay while the machine stays warm, so later
# calls load what earlier ones compiled. LIMIT bounds each command (`timeout`); a bench's own --time-limit
# only stops new cells: keep LIMIT well inside the call's.
set -u
RES=/tmp/res
mkdir -p "$RES"
action=${1:?usage: see the head of bench/gpu.sh}
shift

install_wheel() {  # the carried wheel into /tmp/nb (again only when it changed), the carried kernel caches into /tmp/wc
  local wheels=(.gpu/newton_branch-*.whl) stamp
  [ -f "${wheels[0]}" ] || { echo "no .gpu/newton_branch-*.whl: build it here with python -m pip wheel --no-deps --no-build-isolation -w .gpu ."; exit 2; }
  stamp=$(sha256sum "${wheels[0]}" | cut -c1-16)
  if [ ! -f /tmp/nb/.stamp ] || [ "$(cat /tmp/nb/.stamp)" != "$stamp" ]; then
    rm -rf /tmp/nb && mkdir -p /tmp/nb
    PYTHONPATH=/tmp/site python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/nb "${wheels[0]}" || exit 3
    echo "$stamp" > /tmp/nb/.stamp
  fi
  mkdir -p /tmp/wc/1.19.0
  for t in .gpu/kc-*.tgz; do [ -f "$t" ] && tar xzf "$t" -C /tmp/wc/1.19.0; done
  return 0
}

layout() {  # the environment of every action (the wheel installed by `setup`, or now if a call carries a new one)
  if ls .gpu/newton_branch-*.whl >/dev/null 2>&1; then install_wheel
  elif [ ! -f /tmp/nb/.stamp ]; then echo "no wheel installed and none carried (.gpu/newton_branch-*.whl)"; exit 2; fi
  export PYTHONPATH=/tmp/site:/tmp/nb PYTHONUNBUFFERED=1 WARP_CACHE_PATH=/tmp/wc
  # the PyRoki + jaxls sources of bench/pyroki_kit.sh, when carried (.pyroki), for bench/trajectory.py --pyroki
  [ -d .pyroki/src ] && export PYTHONPATH=$PYTHONPATH:$PWD/.pyroki/src/pyroki_src/src:$PWD/.pyroki/src/jaxls_src/src
  return 0
}

test_copy() {  # DIR: what the tests read, without the package sources (which would shadow the wheel)
  rm -rf "$1" && mkdir -p "$1" && cp -r tests bench examples docs scenes README.md CHANGELOG.md pyproject.toml "$1"/
}

test_workers() {  # pytest-xdist workers that fit the card: NB_TEST_WORKER_GIB (default 10) of device memory each, at most 12
  local mib
  mib=$(nvidia-smi --query-gpu=memory.total --format=csv,noheader,nounits | head -n 1)
  local n=$(( mib / 1024 / ${NB_TEST_WORKER_GIB:-10} ))
  [ "$n" -gt 12 ] && n=12
  [ "$n" -lt 1 ] && n=1
  echo "$n"
}

summary() {  # NAME RC SECONDS: one line per job, and the last lines of its log without Warp's module loads
  echo "== $1: exit $2 after $3 s"
  grep -v "Warning\|^Module \|^\s*$" "$RES/$1.log" | tail -n 6
}

run_one() {  # LIMIT NAME CMD...: one command alone, under timeout, logged as NAME
  local limit=$1 name=$2 t0 rc
  shift 2
  t0=$(date +%s)
  timeout -s INT -k 20 "$limit" "$@" > "$RES/$name.log" 2>&1
  rc=$?
  echo $rc > "$RES/$name.rc"
  summary "$name" "$rc" "$(( $(date +%s) - t0 ))"
}

run_parallel() {  # LIMIT NAME=CMD ...: every command at once, each under timeout, logged as job-NAME
  local limit=$1 job name cmd
  shift
  declare -A start pid
  for job in "$@"; do
    name=${job%%=*}; cmd=${job#*=}
    start[$name]=$(date +%s)
    ( timeout -s INT -k 20 "$limit" bash -c "$cmd" > "$RES/job-$name.log" 2>&1; echo $? > "$RES/job-$name.rc" ) &
    pid[$name]=$!
  done
  for name in "${!pid[@]}"; do wait "${pid[$name]}"; done
  for job in "$@"; do name=${job%%=*}; summary "job-$name" "$(cat "$RES/job-$name.rc")" "$(( $(date +%s) - start[$name] ))"; done
}

collect() {  # NAME [pytest args]: the device tests collected in one process, none run (every file imports: exit 0)
  local name=$1
  shift
  pytest_cuda "/tmp/nbtests-$name" "$RES/$name-collect.log" "$RES/$name-collect.xml" \
    timeout -s INT 120 python -m pytest -p no:cacheprovider -q -m device --collect-only "$@"
  local rc=$?
  echo $rc > "$RES/$name-collect.rc"
  echo "collect: exit $rc, $(grep -E "collected|error" "$RES/$name-collect.log" | tail -n 1)"
}

pytest_cuda() {  # DIR LOG XML [pytest args]: the device tests from a copy DIR, on cuda, seed 1, derandomized
  local dir=$1 log=$2 xml=$3
  shift 3
  test_copy "$dir"
  (cd "$dir" && NEWTON_BRANCH_TEST_DEVICE=cuda NEWTON_BRANCH_HYPOTHESIS=ci NEWTON_BRANCH_TEST_SEED=${NEWTON_BRANCH_TEST_SEED:-1} \
    "$@" --junitxml="$xml" > "$log" 2>&1)
}

case "$action" in
  setup)
    t0=$(date +%s)
    install_wheel
    layout
    nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader | tee "$RES/gpu.txt"
    # from /tmp: the checkout's own newton_branch/ would shadow the installed wheel for `python -c`
    (cd /tmp && python3 -c "import warp as wp, newton, newton_branch; print('warp', wp.__version__, 'newton', newton.__version__, 'newton_branch', newton_branch.__version__, newton_branch.__file__)") 2>&1 | tail -n 1 | tee -a "$RES/gpu.txt"
    echo "setup in $(( $(date +%s) - t0 )) s"
    ;;
  compile)
    limit=${1:?compile LIMIT [GROUP ...]}; shift
    layout
    jobs=()
    while IFS=$'\t' read -r name cmd; do jobs+=("$name=$cmd"); done < <(python3 bench/gpu_recipe.py compile "$@" || echo "recipe-failed	false")
    echo "compile: ${#jobs[@]} jobs at once, each under timeout $limit s"
    run_parallel "$limit" "${jobs[@]}"
    ;;
  ik|contact|trajectory)
    limit=${1:?$action LIMIT [ARG ...]}
    layout
    IFS=$'\t' read -r name cmd < <(python3 bench/gpu_recipe.py "$action" "$@")
    [ -n "${cmd:-}" ] || exit 2
    echo "$action: $cmd"
    run_one "$limit" "$name" bash -c "$cmd"
    ;;
  tests)
    limit=${1:?tests LIMIT [pytest args]}; shift
    layout
    name=${NB_TESTS_NAME:-tests-cuda}  # the outputs' base name (two runs in one session: another name for the second)
    card=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -n 1)
    n=$(test_workers)
    echo "tests: -m device on cuda, $n workers (NB_TEST_WORKER_GIB=${NB_TEST_WORKER_GIB:-10} GiB each), as $name"
    t0=$(date +%s)
    collect "$name" "$@"
    pytest_cuda "/tmp/nbtests-$name" "$RES/$name.log" "$RES/$name.xml" \
      timeout -s INT -k 30 "$limit" python -m pytest -p no:cacheprovider -q -m device -n "$n" --dist loadgroup --durations=15 "$@"
    rc=$?
    echo $rc > "$RES/$name.rc"
    python3 bench/summarize_tests.py "$RES/$name.xml" "$RES/$name.log" --card "$card" > "$RES/$name.md" 2>&1
    summary "$name" "$rc" "$(( $(date +%s) - t0 ))"
    head -n 12 "$RES/$name.md"
    ;;
  collect)
    layout
    collect "${NB_TESTS_NAME:-tests-cuda}" "$@"
    ;;
  sanitize)
    limit=${1:?sanitize LIMIT NAME TOOL [pytest args]}; name=${2:?NAME}; tool=${3:?TOOL}; shift 3
    layout
    t0=$(date +%s)
    pytest_cuda "/tmp/nbtests-$name" "$RES/$name.log" "$RES/$name.xml" \
      timeout -s INT -k 30 "$limit" compute-sanitizer --tool "$tool" --error-exitcode 9 --print-limit 50 \
      python -m pytest -p no:cacheprovider -q -p no:xdist "$@"
    rc=$?
    echo $rc > "$RES/$name.rc"
    summary "$name" "$rc" "$(( $(date +%s) - t0 ))"
    grep -E "ERROR SUMMARY|RACECHECK SUMMARY|LEAK SUMMARY" "$RES/$name.log" | tail -n 3
    ;;
  run)
    limit=${1:?run LIMIT NAME CMD ...}; name=${2:?NAME}; shift 2
    layout
    run_one "$limit" "$name" "$@"
    ;;
  parallel)
    limit=${1:?parallel LIMIT NAME=CMD ...}; shift
    layout
    run_parallel "$limit" "$@"
    ;;
  pack)
    tar czf "$OUT/${1:?pack NAME}.tgz" -C "$RES" . && ls -la "$OUT"
    ;;
  *)
    echo "unknown action '$action': setup, compile, tests, collect, ik, contact, trajectory, sanitize, run, parallel or pack (see the head of bench/gpu.sh)"; exit 2
    ;;
esac
