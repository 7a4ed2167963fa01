#!/usr/bin/env bash
# Set up everything, then run the test suite.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
cd "$ROOT"
export GP3_CACHE="${GP3_CACHE:-$ROOT/.cache/gp3_ros}"
exec "$ROOT/.venv/bin/python" -m pytest -q test "$@"
