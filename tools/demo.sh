#!/usr/bin/env bash
# The demo command of the README: installs what it needs, then runs the built-in demo.
set -euo pipefail
cd "$(dirname "$0")/.."
tools/bootstrap.sh
exec .venv/bin/mcserver demo "$@"
