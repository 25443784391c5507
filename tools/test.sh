#!/usr/bin/env bash
# The test command of the README: installs what the tests need (the Python environment, and
# User-Mode Linux for the real-kernel vcan suite), then runs lint, types, the pytest suite on
# this host, and the vcan-marked tests inside UML on a real SocketCAN vcan0.
# Extra arguments go to the host pytest run (e.g. tools/test.sh -k kinematics).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/system-deps.sh
tools/bootstrap.sh
.venv/bin/ruff check mcserver hw_bridge tests tools
.venv/bin/ruff format --check mcserver hw_bridge tests tools
.venv/bin/mypy mcserver hw_bridge
echo "== pytest on this host"
.venv/bin/python -m pytest "$@"
echo "== pytest -m vcan inside User-Mode Linux (real kernel SocketCAN vcan0)"
.venv/bin/python tools/uml_vcan.py -m vcan tests
