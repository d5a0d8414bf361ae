#!/bin/bash
# Sourced by the GPU-machine scripts: the installed package layout (adapters as newton_branch.adapters)
# of checkout SRC in /tmp/nb, on the path after the kit's /tmp/site, and Warp's kernel cache in /tmp/wc
# with every carried .gpu/kc-*.tgz (bench/prebuild.py) unpacked into it.
#   source bench/device_layout.sh SRC
rm -rf /tmp/nb && mkdir -p /tmp/nb && cp -r "$1/newton_branch" /tmp/nb/ && cp -r "$1/adapters" /tmp/nb/newton_branch/adapters
export PYTHONPATH=/tmp/site:/tmp/nb PYTHONUNBUFFERED=1
mkdir -p /tmp/wc/1.19.0
for t in .gpu/kc-*.tgz; do [ -f "$t" ] && tar xzf "$t" -C /tmp/wc/1.19.0; done
export WARP_CACHE_PATH=/tmp/wc
