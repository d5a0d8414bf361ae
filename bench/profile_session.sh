#!/bin/bash
# The GPU-machine calls of the contact and trajectory profiles (issues 26 and 27: where a substep and a
# trajectory solve spend their GPU time), after the kit and `bash bench/gpu_session.sh setup` (see
# bench/README.md, "A GPU session"); results under /tmp/res.
#   bash bench/profile_session.sh compile LIMIT   # every module the profiles need, one process per configuration, untimed
#   bash bench/profile_session.sh profile LIMIT   # contact (ANYmal, cube pile) and trajectory FR3 / UR10 cells with --profile, one quiet process
#   bash bench/profile_session.sh both LIMIT      # compile, then profile, in one call
#   bash bench/profile_session.sh before LIMIT    # the contact ANYmal profile on the wheel in .gpu/before/ (the code before a change)
#   bash bench/profile_session.sh prepare LIMIT   # one call: the compiles of `before` and `compile` at once, then before's profile
#   bash bench/profile_session.sh contact LIMIT   # one call, contact only: its compiles, then its profile (CONTACT_BATCHES)
#   bash bench/profile_session.sh quick LIMIT     # one call: contact's and the FR3 cell's compiles, then both profiles
#   bash bench/profile_session.sh warm LIMIT      # one call: the compiles of `before` (if .gpu/before/ has a wheel), contact's and the FR3 cell's at once
#   bash bench/profile_session.sh map LIMIT       # the ANYmal B = 1 profile on both wheels, then the contact map (MAP_BATCHES), no profile
#   bash bench/profile_session.sh fr3 LIMIT       # the FR3 B = 1, T = 128 cell with --profile, alone
set -u
CONTACT_CONFIGS="dense/levels dense/serial+specialize tree/levels tree/serial+specialize tree/fused"
TRAJ_CONFIGS=${TRAJ_CONFIGS:-"chrono/fused@64 chrono/fused@128 chrono/cooperative@64 chrono/cooperative@128 cyclic/fused@64 cyclic/fused@128 cyclic/cooperative@64 cyclic/cooperative@128"}
UR10_CONFIGS="cyclic/cooperative@64 cyclic/fused@64 chrono/fused@64"
CONTACT_BATCHES=${CONTACT_BATCHES:-"1 16 256 1024"}
MAP_BATCHES=${MAP_BATCHES:-"1 16 256 1024 4096 16384"}
CONTACT_SCENES=${CONTACT_SCENES:-"anymal cubes"}  # the G1's 35-dof modules compile apart (dense/serial+specialize: minutes)
BEFORE="env PYTHONPATH=/tmp/site:/tmp/nb-before"
action=${1:?compile, profile, both, before, prepare, contact or quick}; limit=${2:?LIMIT seconds}
S=bench/gpu_session.sh
jobs=()

contact_jobs() {  # the current wheel's contact modules, per scene and configuration
  local i=0 scene c
  for scene in $CONTACT_SCENES; do
    for c in $CONTACT_CONFIGS; do
      jobs+=("warm-contact-$i=python bench/contact.py --scenes $scene --batches 1 --configs $c --out /tmp/res/warm/contact-$i"); i=$((i + 1))
    done
  done
}

contact_profile() {  # LIMIT: the contact cells with --profile, alone
  bash $S timed "$1" contact python bench/contact.py --scenes $CONTACT_SCENES --batches $CONTACT_BATCHES --profile \
    --time-limit $(( $1 - 40 )) --out /tmp/res/contact
}

fr3_jobs() {  # the FR3 B = 1, T = 128 cell's modules, per configuration
  local i=0 c
  for c in $TRAJ_CONFIGS; do
    jobs+=("warm-fr3-$i=python bench/trajectory.py --robots fr3 --problems 1 --frames 128 --configs $c --out /tmp/res/warm/fr3-$i"); i=$((i + 1))
  done
}

fr3_profile() {  # LIMIT: the FR3 B = 1, T = 128 cell with --profile, alone
  bash $S timed "$1" traj-fr3 python bench/trajectory.py --robots fr3 --problems 1 --frames 128 --configs $TRAJ_CONFIGS \
    --profile --out /tmp/res/traj-fr3
}

compile_jobs() {  # the current wheel's modules: contact per scene and configuration, trajectory per configuration
  contact_jobs
  fr3_jobs
  local i=0 c
  for c in $UR10_CONFIGS; do
    jobs+=("warm-ur10-$i=python bench/trajectory.py --robots ur10 --problems 1 --frames 128 --configs $c --out /tmp/res/warm/ur10-$i"); i=$((i + 1))
  done
}

before_jobs() {  # the older wheel (.gpu/before/) installed apart, and its contact modules; none there: skipped
  if ! ls .gpu/before/newton_branch-*.whl >/dev/null 2>&1; then echo "no wheel in .gpu/before/: the older wheel's runs are skipped"; return 0; fi
  rm -rf /tmp/nb-before && python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/nb-before .gpu/before/newton_branch-*.whl || exit 3
  local i=0 c
  for c in $CONTACT_CONFIGS; do
    jobs+=("warm-before-$i=$BEFORE python bench/contact.py --scenes anymal --batches 1 --configs $c --out /tmp/res/warm/before-$i"); i=$((i + 1))
  done
}

before_profile() {  # LIMIT: the ANYmal B = 1, 16 (BEFORE_BATCHES) profile on the older wheel, alone (if installed)
  if [ ! -d /tmp/nb-before ]; then echo "no older wheel installed (before_jobs): its profile is skipped"; return 0; fi
  bash $S timed "$1" contact-before $BEFORE python bench/contact.py --scenes anymal --batches ${BEFORE_BATCHES:-1 16} --profile --time-limit $(( $1 - 40 )) \
    --out /tmp/res/contact-before
}

case "$action" in
  compile)
    compile_jobs
    bash $S parallel "$limit" "${jobs[@]}"
    ;;
  profile)  # the limit split: contact 50%, FR3 30%, UR10 the rest
    contact_profile $(( limit * 50 / 100 ))
    fr3_profile $(( limit * 30 / 100 ))
    bash $S timed $(( limit * 20 / 100 - 10 )) traj-ur10 python bench/trajectory.py --robots ur10 --problems 256 --frames 128 \
      --configs $UR10_CONFIGS --profile --out /tmp/res/traj-ur10
    ;;
  both)
    bash "$0" compile $(( limit * 45 / 100 ))
    bash "$0" profile $(( limit * 55 / 100 - 10 ))
    ;;
  before)  # compile (one process per configuration), then the profile, all on the older wheel
    before_jobs
    t0=$(date +%s)
    bash $S parallel $(( limit * 55 / 100 )) "${jobs[@]}"
    before_profile $(( limit - $(date +%s) + t0 - 10 ))
    ;;
  prepare)  # every compile of both wheels at once, then the older wheel's profile alone
    before_jobs
    compile_jobs
    t0=$(date +%s)
    bash $S parallel $(( limit * 65 / 100 )) "${jobs[@]}"
    before_profile $(( limit - $(date +%s) + t0 - 10 ))
    ;;
  contact)
    contact_jobs
    t0=$(date +%s)
    bash $S parallel $(( limit * 50 / 100 )) "${jobs[@]}"
    contact_profile $(( limit - $(date +%s) + t0 - 10 ))
    ;;
  quick)  # the limit split: compiles 45%, contact's profile 35%, the FR3's the rest
    contact_jobs
    fr3_jobs
    t0=$(date +%s)
    bash $S parallel $(( limit * 45 / 100 )) "${jobs[@]}"
    contact_profile $(( limit * 35 / 100 ))
    fr3_profile $(( limit - $(date +%s) + t0 - 10 ))
    ;;
  warm)
    before_jobs
    contact_jobs
    fr3_jobs
    bash $S parallel "$limit" "${jobs[@]}"
    ;;
  map)  # the limit split: both wheels' ANYmal B = 1 profiles 30%, the map the rest
    t0=$(date +%s)
    BEFORE_BATCHES=1 before_profile $(( limit * 15 / 100 ))
    bash $S timed $(( limit * 15 / 100 )) contact-after python bench/contact.py --scenes anymal --batches 1 --profile \
      --out /tmp/res/contact-after
    rest=$(( limit - $(date +%s) + t0 - 10 ))
    bash $S timed "$rest" contact-map python bench/contact.py --scenes $CONTACT_SCENES --batches $MAP_BATCHES \
      --time-limit $(( rest - 60 )) --out /tmp/res/contact-map
    ;;
  fr3)
    fr3_profile "$limit"
    ;;
  *) echo "unknown action $action: compile, profile, both, before, prepare, contact, quick, warm, map or fr3"; exit 2 ;;
esac
