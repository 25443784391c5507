#!/usr/bin/env bash
# FK against the peer library basic-robotics (SP.FK): it needs numba, scipy, trimesh and more,
# so it gets a venv of its own (.venv-peer) with this project installed beside it.
#   tools/bench_fk_peer.sh --out docs/bench-fk-peer.json
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv-peer/bin/python ]; then
  [ -x .venv/bin/python ] || bash tools/bootstrap.sh   # the project's own Python first
  .venv/bin/python -m venv .venv-peer                   # same interpreter, separate packages
  .venv-peer/bin/pip install -q --upgrade pip
  .venv-peer/bin/pip install -q -e . "basic-robotics==1.0.2"
fi
exec .venv-peer/bin/python tools/bench_fk_peer.py "$@"
