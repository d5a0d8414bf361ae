#!/bin/bash
# The GPU-machine calls of the contact and trajectory profiles (issues 26 and 27: where a substep and a
# trajectory solve spend their GPU time), after the kit and `bash bench/gpu_session.sh setup` (see
# bench/README.md, "A GPU session"); results under /tmp/res.
#   bash bench/profile_session.sh compile LIMIT   # every module the profiles need, one process per configuration, untimed
#   bash bench/profile_session.sh profile LIMIT   # contact ANYmal and trajectory FR3 / UR10 cells with --profile, one quiet process
#   bash bench/profile_session.sh both LIMIT      # compile, then profile, in one call
set -u
CONTACT_CONFIGS="dense/levels dense/serial+specialize tree/levels tree/fused"
TRAJ_CONFIGS="chrono/fused@64 chrono/fused@128 chrono/cooperative@64 chrono/cooperative@128 cyclic/fused@64 cyclic/fused@128 cyclic/cooperative@64 cyclic/cooperative@128"
UR10_CONFIGS="cyclic/cooperative@64 cyclic/fused@64 chrono/fused@64"
CONTACT_BATCHES=${CONTACT_BATCHES:-"1 16 256 1024"}
action=${1:?compile, profile or both}; limit=${2:?LIMIT seconds}
S=bench/gpu_session.sh
case "$action" in
  compile)
    jobs=()
    i=0
    for c in $CONTACT_CONFIGS; do
      jobs+=("warm-contact-$i=python bench/contact.py --scenes anymal --batches 1 --configs $c --out /tmp/res/warm/contact-$i"); i=$((i + 1))
    done
    i=0
    for c in $TRAJ_CONFIGS; do
      jobs+=("warm-fr3-$i=python bench/trajectory.py --robots fr3 --problems 1 --frames 128 --configs $c --out /tmp/res/warm/fr3-$i"); i=$((i + 1))
    done
    i=0
    for c in $UR10_CONFIGS; do
      jobs+=("warm-ur10-$i=python bench/trajectory.py --robots ur10 --problems 1 --frames 128 --configs $c --out /tmp/res/warm/ur10-$i"); i=$((i + 1))
    done
    bash $S parallel "$limit" "${jobs[@]}"
    ;;
  profile)  # the limit split: contact 45%, FR3 35%, UR10 the rest
    bash $S timed $(( limit * 45 / 100 )) contact python bench/contact.py --scenes anymal --batches $CONTACT_BATCHES --profile \
      --time-limit $(( limit * 45 / 100 - 40 )) --out /tmp/res/contact
    bash $S timed $(( limit * 35 / 100 )) traj-fr3 python bench/trajectory.py --robots fr3 --problems 1 --frames 128 --configs $TRAJ_CONFIGS \
      --profile --out /tmp/res/traj-fr3
    bash $S timed $(( limit * 20 / 100 - 10 )) traj-ur10 python bench/trajectory.py --robots ur10 --problems 256 --frames 128 \
      --configs $UR10_CONFIGS --profile --out /tmp/res/traj-ur10
    ;;
  both)
    bash "$0" compile $(( limit * 45 / 100 ))
    bash "$0" profile $(( limit * 55 / 100 - 10 ))
    ;;
  *) echo "unknown action $action: compile, profile or both"; exit 2 ;;
esac
