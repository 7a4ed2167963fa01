#!/usr/bin/env bash
# Set up everything, then run the main job: the ROS 2 node stack drives the default town with the
# shipped GP3Net model, records every topic to MCAP and prints the per-route metrics table.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/setup.sh"
exec "$ROOT/.venv/bin/gp3" stack --town town01 --routes "${GP3_ROUTES:-5}" \
  --record "${GP3_RECORD:-recordings/gp3_town01_$(date +%Y%m%d_%H%M%S).mcap}" "$@"
