#!/usr/bin/env bash
# The PyRoki + jaxls sources behind bench/trajectory.py --pyroki, at the pinned commits of
# bench/pyroki_baseline.py, into the git-ignored .pyroki/src (carry it to the GPU machine).
#   bash bench/pyroki_kit.sh PYROKI_GIT JAXLS_GIT     # clones or git dirs of chungmin99/pyroki, brentyi/jaxls
# Then: PYTHONPATH=.pyroki/src/pyroki_src/src:.pyroki/src/jaxls_src/src (beside jax). Their pure-Python
# dependencies the GPU image lacks go into the GPU kit as wheels:
#   bash ../shared/gpu/make-kit.sh jaxlie==1.5.0 jax_dataclasses==1.6.3 loguru==0.7.3 termcolor yourdfpy==0.0.60 trimesh==4.5.3
# Never `pip install jaxls`: that PyPI name is another project.
set -euo pipefail
[ $# -eq 2 ] || { echo "usage: bash bench/pyroki_kit.sh PYROKI_GIT JAXLS_GIT"; exit 2; }
cd "$(dirname "$0")/.."
commit() { python3 -c "import sys; sys.path.insert(0, 'bench'); import pyroki_baseline as pb; print(pb.$1)"; }
rm -rf .pyroki/src && mkdir -p .pyroki/src/pyroki_src .pyroki/src/jaxls_src
git --git-dir="$(git -C "$1" rev-parse --absolute-git-dir 2>/dev/null || echo "$1")" archive "$(commit PYROKI_COMMIT)" src LICENSE | tar -x -C .pyroki/src/pyroki_src
git --git-dir="$(git -C "$2" rev-parse --absolute-git-dir 2>/dev/null || echo "$2")" archive "$(commit JAXLS_COMMIT)" src LICENSE | tar -x -C .pyroki/src/jaxls_src
# the viewer needs viser, which the benchmark does not use
printf '"""Stubbed out by bench/pyroki_kit.sh: the viewer needs viser, which the benchmark does not use."""\n' \
  > .pyroki/src/pyroki_src/src/pyroki/viewer/__init__.py
echo "PyRoki $(commit PYROKI_COMMIT) and jaxls $(commit JAXLS_COMMIT) in .pyroki/src"
