#!/bin/bash
# The GPU-machine calls of issue 25 (single-frame IK: auto runs the fastest kernel), after the kit and
# `bash bench/gpu_session.sh setup` (see bench/README.md, "A GPU session"); results under /tmp/res.
#   bash bench/issue25_session.sh cold LIMIT     # per robot, cold: native's first call beside each candidate's (15 processes at once)
#   bash bench/issue25_session.sh tune LIMIT     # newton-branch tune, seven robots x six batches, three candidates
#   bash bench/issue25_session.sh sweep LIMIT    # bench/ik.py native + auto (reading the tuned cache), then the collision rows
#   bash bench/issue25_session.sh both LIMIT     # tune, then sweep, in one call
#   bash bench/issue25_session.sh candidates LIMIT  # no tuner: native, auto and the candidates in one sweep
#   bash bench/issue25_session.sh small LIMIT    # one call: the four small robots, cold compiles then a sweep at B = 1, 16, 256
set -u
ROBOTS="ur10 fr3 allegro anymal g1 g1_hands h1"
CANDIDATES="tree/serial+specialize tree/instance_blocks+specialize tree/levels"
BATCHES="1 16 256 1024 4096 16384"
action=${1:?cold, tune, sweep or both}; limit=${2:?LIMIT seconds}
S=bench/gpu_session.sh
case "$action" in
  cold)
    # every compile at once: a small robot's rows in one process; a large robot's native, serial and
    # instance-blocks modules in three (--no-native: no reference, ungated), so that no chain of cold
    # compiles runs one after another; each row records construction and first call, cold or warm
    jobs=()
    for r in ur10 fr3 allegro anymal; do
      jobs+=("cold-$r=python bench/ik.py --robots $r --batches 1 --configs $CANDIDATES --warm 1 --timed 3 --out /tmp/res/cold-$r")
    done
    for r in g1 g1_hands h1; do
      jobs+=("cold-$r=python bench/ik.py --robots $r --batches 1 --configs tree/levels --warm 1 --timed 3 --out /tmp/res/cold-$r")
      jobs+=("cold-$r-serial=python bench/ik.py --robots $r --batches 1 --configs tree/serial+specialize --no-native --warm 1 --timed 3 --out /tmp/res/cold-$r-serial")
      jobs+=("cold-$r-ib=python bench/ik.py --robots $r --batches 1 --configs tree/instance_blocks+specialize --no-native --warm 1 --timed 3 --out /tmp/res/cold-$r-ib")
    done
    jobs+=("cold-collision=python bench/ik.py --robots g1 --batches 1 --configs tree/levels --collision --native-jacobian autodiff --warm 1 --timed 3 --out /tmp/res/cold-collision")
    jobs+=("cold-collision-auto=python bench/ik.py --robots g1 --batches 1 --configs auto --collision --no-native --warm 1 --timed 3 --out /tmp/res/cold-collision-auto")
    bash $S parallel "$limit" "${jobs[@]}"
    ;;
  tune)
    # per robot a share of the limit weighted by its cost (native's large batches dominate: H1 at B=16384
    # takes 2 s per solve on an H200); from /tmp, so that the checkout's sources do not shadow the wheel
    weights="ur10:7 fr3:7 allegro:11 anymal:11 g1:15 g1_hands:22 h1:27"
    cmd=""
    for rw in $weights; do
      r=${rw%%:*}; share=$(( (limit - 30) * ${rw##*:} / 100 ))
      cmd+="(cd /tmp && timeout $((share + 20)) python -m newton_branch.apps.cli tune $r --batch $BATCHES --candidates $CANDIDATES"
      cmd+=" --cache /tmp/res/tuning.json --budget $share --json > /tmp/res/tune-$r.json 2> /tmp/res/tune-$r.log); echo $r exit \$?;"
      cmd+=" grep -E 'winner|no candidate' /tmp/res/tune-$r.log | tail -n 6;"
    done
    bash $S timed "$limit" tune bash -c "$cmd"
    ;;
  sweep)
    # the auto sweep first (what the issue shows), then the collision rows in what is left
    bash $S timed "$limit" sweep bash -c "python bench/ik.py --robots $ROBOTS --batches $BATCHES --configs auto \
      --tuning-cache /tmp/res/tuning.json --profile --time-limit $((limit - 100)) --out /tmp/res/ik-auto; \
      python bench/ik.py --robots g1 --batches 1 256 4096 --configs auto --collision --native-jacobian autodiff --time-limit 45 \
      --tuning-cache /tmp/res/tuning.json --out /tmp/res/ik-collision"
    ;;
  candidates)  # without the tuner: native, auto (the cost model's pick) and the candidates in one clean sweep
    bash $S timed "$limit" sweep bash -c "python bench/ik.py --robots $ROBOTS --batches $BATCHES --configs auto tree/serial+specialize \
      tree/instance_blocks+specialize --profile --time-limit $((limit - 60)) --out /tmp/res/ik-auto"
    ;;
  small)  # one call, the four small robots: cold compiles in parallel, then native, auto and the candidates at B = 1, 16, 256
    jobs=()
    for r in ur10 fr3 allegro anymal; do
      jobs+=("cold-$r=python bench/ik.py --robots $r --batches 1 --configs tree/serial+specialize tree/instance_blocks+specialize --warm 1 --timed 3 --out /tmp/res/cold-$r")
    done
    t0=$(date +%s)
    bash $S parallel $(( limit / 2 )) "${jobs[@]}"
    left=$(( limit - $(date +%s) + t0 - 20 ))
    bash $S timed "$left" sweep python bench/ik.py --robots ur10 fr3 allegro anymal --batches 1 16 256 --configs auto tree/serial+specialize \
      tree/instance_blocks+specialize --profile --time-limit $(( left - 40 )) --out /tmp/res/ik-small
    ;;
  both)  # tune, then sweep, in one call: the limit split 45 / 55
    bash "$0" tune $(( limit * 45 / 100 ))
    bash "$0" sweep $(( limit * 55 / 100 - 10 ))
    ;;
  *) echo "unknown action $action: cold, tune, sweep or both"; exit 2 ;;
esac
