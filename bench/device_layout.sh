#!/bin/bash
# Sourced by the GPU-machine scripts (after the kit's install-on-device.sh): the package installed from
# the wheel carried in .gpu/ (built here with `python -m pip wheel --no-deps --no-build-isolation -w .gpu .`:
# adapters as newton_branch.adapters, the shipped robots and scenes, the built-in solvers' entry points)
# into /tmp/nb, on the path after the kit's /tmp/site; Warp's kernel cache in /tmp/wc with every carried
# .gpu/kc-*.tgz (bench/prebuild.py) unpacked into it; the PyRoki sources of .pyroki/src where carried.
#   source bench/device_layout.sh
set -e
wheels=(.gpu/newton_branch-*.whl)
[ -f "${wheels[0]}" ] || { echo "no .gpu/newton_branch-*.whl: build it here with python -m pip wheel --no-deps --no-build-isolation -w .gpu ."; exit 2; }
rm -rf /tmp/nb && mkdir -p /tmp/nb
python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/nb "${wheels[0]}"
export PYTHONPATH=/tmp/site:/tmp/nb PYTHONUNBUFFERED=1
# the PyRoki + jaxls sources of bench/pyroki_kit.sh, when carried (.pyroki), for bench/trajectory.py --pyroki
[ -d .pyroki/src ] && export PYTHONPATH=$PYTHONPATH:$PWD/.pyroki/src/pyroki_src/src:$PWD/.pyroki/src/jaxls_src/src
mkdir -p /tmp/wc/1.19.0
for t in .gpu/kc-*.tgz; do [ -f "$t" ] && tar xzf "$t" -C /tmp/wc/1.19.0; done
export WARP_CACHE_PATH=/tmp/wc
set +e
