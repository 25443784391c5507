#!/usr/bin/env bash
# The test command of the README: installs what the tests need, then runs lint, types and the
# whole pytest suite. Extra arguments go to pytest (e.g. tools/test.sh -k kinematics).
set -euo pipefail
cd "$(dirname "$0")/.."
tools/bootstrap.sh
.venv/bin/ruff check mcserver hw_bridge tests tools
.venv/bin/ruff format --check mcserver hw_bridge tests tools
.venv/bin/mypy mcserver hw_bridge
.venv/bin/python -m pytest "$@"
