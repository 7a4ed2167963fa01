#!/usr/bin/env bash
# Set up everything, then run the main job: drive the default town and print the metrics table.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
exec "$ROOT/.venv/bin/gp3" drive --agent autopilot --routes "${GP3_ROUTES:-5}" "$@"
