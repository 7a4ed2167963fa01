"""gp3 bench stack --callback-times: each node's subscription callbacks timed (wait from the
send, run, preempted, GC) into one file per process, summarised per node and topic."""

from __future__ import annotations

import gc
import time

from gp3_ros.benchmarks.stack import callback_times
from gp3_ros.nodes.common import CallbackTimes


def test_callbacks_are_timed_and_summarised_per_node_and_topic(tmp_path):
    times = CallbackTimes(str(tmp_path))
    got = []

    def busy(msg) -> None:  # 20 ms of wall time, about none of it on the CPU
        got.append(msg)
        time.sleep(0.02)

    def collecting(msg, info) -> None:
        got.append((msg, info["source_timestamp"]))
        gc.collect()

    a = times.wrap("planner_node", "/gp3/bev/future", busy)
    b = times.wrap("recorder_node", "/gp3/control/command", collecting, with_info=True)
    sent = time.time_ns() - 5_000_000  # sent 5 ms ago
    for i in range(3):
        a(i, {"source_timestamp": sent})
    b("x", {"source_timestamp": sent})
    assert got == [0, 1, 2, ("x", sent)]
    times.close()
    out = callback_times(tmp_path)
    fut, cmd = out["planner_node /gp3/bev/future"], out["recorder_node /gp3/control/command"]
    assert fut["n"] == 3 and cmd["n"] == 1
    assert fut["wait_ms"][0] >= 5.0 and fut["run_ms"][0] >= 20.0
    assert fut["preempted_ms"][0] >= 15.0  # sleeping is wall time without CPU
    assert cmd["gc_ms"][0] > 0.0 and fut["gc_ms"][2] == 0.0
