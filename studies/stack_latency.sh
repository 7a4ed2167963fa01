#!/usr/bin/env bash
# The stack's command latency (issue 21), on a quiet machine: the figures of docs/ros.md, Speed.
#
#   bash studies/stack_latency.sh [OUT_DIR]      (default reports/stack_latency; about 3 minutes)
#
# Six runs of `gp3 bench stack` (20-60 s each; on a loaded machine the last are skipped rather
# than the total passing 6 minutes) (300 lockstep steps on town01 `regular`, the shipped gp3
# policy, every node and the recorder at their config/nodes.yaml realtime_priority, per-callback
# timings), one after the other:
#   processes / composed (--compose) x prediction.lag_steps 0 (the shipped policy's) / 1,
#   then --mode realtime (10 Hz, deadline misses) for processes and composed with lag 1.
# Each writes OUT_DIR/<name>.json (its --report); the table at the end is p50 / p90 / p99 / max,
# steps/s or deadline misses, and the 1-minute load average before and after each run (a figure
# is a quiet-machine figure only when that load stays well under 1; with SCHED_FIFO the load of
# other work shows as the kernel's 50 ms fair-server stalls, docs/ros.md "Speed"). The
# background PPO run, if one is going, is left alone: say it was running when you quote the
# figures.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-reports/stack_latency}
mkdir -p "$OUT"
export GP3_CACHE=${GP3_CACHE:-$PWD/.cache/gp3_ros}
GP3=${GP3:-.venv/bin/gp3}
uptime
run() {  # name, then the bench's arguments; none started past 4 minutes (total under 6)
  local name=$1; shift
  if (( SECONDS > 240 )); then echo "== $name: skipped (past 4 minutes)" >&2; return; fi
  echo "== $name: gp3 bench stack $* ($(date -u +%H:%M:%S), load $(cut -d' ' -f1 /proc/loadavg))" >&2
  rm -f "$OUT/$name.json"
  timeout -s INT 110 "$GP3" bench stack --callback-times "$@" --report "$OUT/$name.json" \
    > "$OUT/$name.log" 2>&1 || echo "   $name failed: see $OUT/$name.log" >&2
}
run processes_lag0
run processes_lag1 --lag-steps 1
run composed_lag0 --compose
run composed_lag1 --compose --lag-steps 1
run processes_lag1_realtime --lag-steps 1 --mode realtime
run composed_lag1_realtime --compose --lag-steps 1 --mode realtime
.venv/bin/python - "$OUT" <<'EOF'
import json, sys
from pathlib import Path

print(f"{'run':26} {'p50':>6} {'p90':>6} {'p99':>6} {'max':>7}  {'rate / misses':>16}  load")
for name in ("processes_lag0", "processes_lag1", "composed_lag0", "composed_lag1",
             "processes_lag1_realtime", "composed_lag1_realtime"):
    path = Path(sys.argv[1]) / f"{name}.json"
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        print(f"{name:26} (no result)")
        continue
    rate = (f"{d['steps_per_s']:.1f} steps/s" if "steps_per_s" in d else
            f"{d['deadline_misses']}/{d['steps']} missed")
    print(f"{name:26} {d['p50_ms']:6.1f} {d['p90_ms']:6.1f} {d['p99_ms']:6.1f} "
          f"{d['max_ms']:7.1f}  {rate:>16}  {d['load_before']:.2f} -> {d['load_after']:.2f}")
EOF
