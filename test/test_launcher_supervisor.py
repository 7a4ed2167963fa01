"""Supervision without DDS: a node's exit reported at once (node, exit code or signal, sim time,
wall time), recorded in node_events, respawned after its delay; what a run lost (plain processes
stand in for the nodes; a fake clock)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from types import SimpleNamespace

import pytest

from gp3_ros.core.files import write_json_atomic
from gp3_ros.nodes.launcher import StackResult, recording_gaps, run_losses
from gp3_ros.nodes.supervisor import RespawnPolicy, Supervisor


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def sleeper(code: int | None = None):
    body = "import time; time.sleep(60)" if code is None else f"import sys; sys.exit({code})"
    return subprocess.Popen([sys.executable, "-c", body])


def make(tmp_path, policies, exits=None):
    exits = exits or {}
    said, started = [], []
    clock = Clock()

    def start(name, restart):
        proc = sleeper(None if restart else exits.get(name))
        started.append((name, restart, proc))
        return SimpleNamespace(name=name, proc=proc)

    sup = Supervisor(policies, start, lambda: 12.5, said.append, tmp_path / "node_events.json",
                     clock, ends_run="bridge")
    return sup, clock, said, started


def wait_exit(proc):
    proc.wait(10)


def test_an_exit_is_reported_at_once_recorded_and_the_node_respawned(tmp_path):
    sup, clock, said, started = make(tmp_path, {"pred": RespawnPolicy(True, 2.0),
                                                "rec": RespawnPolicy(False)})
    try:
        for n in ("pred", "rec", "bridge"):
            sup.start(n)
        assert sup.poll() == []
        victim = sup.nodes["pred"].proc
        victim.send_signal(signal.SIGKILL)
        wait_exit(victim)
        clock.t = 5.0
        ev = sup.poll()
        assert [(e["node"], e["event"], e["signal"], e["exit_code"], e["respawn"], e["pid"],
                 e["sim_time_s"], e["run_time_s"]) for e in ev] == [
            ("pred", "exited", "SIGKILL", None, True, victim.pid, 12.5, 5.0)]
        assert ev[0]["wall_time"].endswith("+00:00")
        assert len(said) == 1 and "pred" in said[0] and "SIGKILL" in said[0] \
            and "sim 12.5 s" in said[0] and "respawning in 2 s" in said[0]
        clock.t = 6.9
        assert sup.poll() == []  # not before respawn_delay
        clock.t = 7.0
        ev = sup.poll()
        assert [(e["node"], e["event"], e["restart"]) for e in ev] == [("pred", "respawned", 1)]
        assert sup.alive("pred") and sup.nodes["pred"].proc.pid != victim.pid
        assert json.loads((tmp_path / "node_events.json").read_text()) == sup.events
        other = sup.nodes["rec"].proc
        other.terminate()
        wait_exit(other)
        ev = sup.poll()
        assert ev[0]["signal"] == "SIGTERM" and ev[0]["respawn"] is False
        assert sup.poll() == []  # one event per exit
        sup.stop()
        assert sup.down_at_end() == ["rec"]
    finally:
        for _, _, p in started:
            p.kill()


def test_a_bad_parameter_is_not_respawned_and_the_runs_end_is_no_event(tmp_path):
    sup, clock, said, started = make(tmp_path, {"pred": RespawnPolicy(True, 0.0)},
                                     exits={"pred": 2, "bridge": 0})
    try:
        sup.start("pred")
        sup.start("bridge")
        for n in ("pred", "bridge"):
            wait_exit(sup.nodes[n].proc)
        ev = sup.poll()
        assert [(e["node"], e["exit_code"], e["respawn"]) for e in ev] == [("pred", 2, False)]
        clock.t = 10.0
        assert sup.poll() == [] and len(started) == 2
    finally:
        for _, _, p in started:
            p.kill()


def result(steps=10, commands=10, interrupted=False):
    return StackResult([], [], steps, {}, None, 0, interrupted, [], [], commands, 0)


def test_what_a_run_lost(tmp_path):
    rec = tmp_path / "run.mcap"
    sup = Supervisor({}, lambda n, r: None)
    assert run_losses(result(), sup, rec, False) == []
    assert "never drove" in run_losses(result(commands=0), sup, rec, False)[0]
    sup.events += [{"node": "recorder_node", "event": "exited", "sim_time_s": 3.0,
                    "run_time_s": 4.0}]
    sup.nodes["recorder_node"] = SimpleNamespace(proc=SimpleNamespace(poll=lambda: 1))
    lost = run_losses(result(), sup, rec, False)
    assert len(lost) == 1 and "stopped early" in lost[0] and "sim 3.0 s" in lost[0]
    # respawned: the recorder's state file names the missing span
    sup.events += [{"node": "recorder_node", "event": "respawned", "sim_time_s": 4.0,
                    "run_time_s": 5.5}]
    write_json_atomic(tmp_path / "run.mcap.recorder.json", {"state": "closed", "gaps": [
        {"after_file": "run.mcap", "before_file": "run_1.mcap", "start_ns": 1_700_000_000 * 10 ** 9,
         "end_ns": 1_700_000_002 * 10 ** 9, "duration_s": 2.0, "previous_pid": 1}]})
    assert recording_gaps(rec)[0]["words"].endswith("(2.0 s), between run.mcap and run_1.mcap")
    lost = run_losses(result(), sup, rec, False)
    assert len(lost) == 1 and "misses a span" in lost[0] and "2.0 s" in lost[0]
    assert [e["event"] for e in sup.events][-1] == "recording_gap"
    assert run_losses(result(interrupted=True), sup, rec, False) == []


def test_every_node_awaits_the_matches_of_each_subscriber_of_its_topics_in_the_run():
    """A recorder slow to discover the planner under load missed the first 42, 52 and 47
    commands of 300 while the graph already listed its subscription: each node's publishers
    wait for the matches of every node of the run that takes their topic."""
    from gp3_ros.nodes import contract as C
    from gp3_ros.nodes.launcher import await_matched_lists, await_publishers_list
    from gp3_ros.nodes.settings import NodesConfig

    stack = ["trajectory_prediction_node", "future_mask_node", "planner_node", "sim_bridge_node"]
    lists = await_matched_lists(stack + ["recorder_node"], [t.name for t in C.TOPICS])
    counts = {n: dict(x.split("=") for x in v) for n, v in lists.items()}
    assert counts["planner_node"][C.COMMAND.name] == "2"  # the bridge and the recorder
    assert counts["sim_bridge_node"][C.EGO_STATE.name] == "4"
    assert counts["trajectory_prediction_node"][C.PREDICTIONS.name] == "2"
    assert counts["future_mask_node"][C.FUTURE.name] == "2"
    assert all(counts[n][C.DIAGNOSTICS.name] == "1" for n in stack)  # the recorder's
    assert C.DIAGNOSTICS.name not in counts["recorder_node"]  # its own subscription
    # recording only the commands: the others wait for no recorder
    lists = await_matched_lists(stack + ["recorder_node"], [C.COMMAND.name])
    assert dict(x.split("=") for x in lists["sim_bridge_node"])[C.EGO_STATE.name] == "3"
    assert dict(x.split("=") for x in lists["planner_node"])[C.COMMAND.name] == "2"
    # without a recorder the stack's lists are the bridge's documented defaults
    lists = await_matched_lists(stack)
    bridge = NodesConfig().sim_bridge_node.ros__parameters
    assert lists["sim_bridge_node"] == bridge.await_matched
    assert await_publishers_list(stack) == bridge.await_publishers
    assert await_publishers_list(["planner_node", "sim_bridge_node"]) == [f"{C.COMMAND.name}=1"]
    assert lists["planner_node"] == [f"{C.COMMAND.name}=1"]


def test_a_publisher_short_of_its_matches_is_named_and_a_bad_entry_is_refused():
    from gp3_ros.core.config import from_dict
    from gp3_ros.core.errors import ConfigError
    from gp3_ros.nodes.common import Gp3Node
    from gp3_ros.nodes.settings import NodesConfig

    class Pub:
        def __init__(self, topic, matched):
            self.topic_name, self.matched = topic, matched

        def get_subscription_count(self):
            return self.matched

    node = SimpleNamespace(publishers=[Pub("/gp3/control/command", 1), Pub("/diagnostics", 1)])
    wanted = {"/gp3/control/command": 2, "/diagnostics": 1, "/gp3/viz/bev": 1}
    assert Gp3Node.unmatched(node, wanted) == {"/gp3/control/command": "1/2 matched"}
    node.publishers[0].matched = 2
    assert Gp3Node.unmatched(node, wanted) == {}  # /gp3/viz/bev: not published, not awaited
    for bad in ("/gp3/control/command", "/nope=1", "/gp3/control/command=x"):
        with pytest.raises(ConfigError, match="await_matched entry"):
            from_dict(NodesConfig, {"planner_node": {"ros__parameters": {
                "await_matched": [bad]}}})


def test_a_recording_without_a_topic_the_run_published_is_a_loss(tmp_path):
    """Under load a recorder once matched neither the prediction node's nor the future-mask
    node's publishers and recorded none of their 42 steps' messages: the run says so."""
    from gp3_ros.nodes import contract as C

    rec = tmp_path / "run.mcap"
    sup = Supervisor({}, lambda n, r: None)
    running = SimpleNamespace(proc=SimpleNamespace(poll=lambda: None))
    for n in ("sim_bridge_node", "trajectory_prediction_node", "future_mask_node",
              "planner_node", "recorder_node"):
        sup.nodes[n] = running
    counts = {t.name: 42 for t in C.TOPICS}
    write_json_atomic(tmp_path / "run.mcap.recorder.json",
                      {"state": "closed", "gaps": [], "topic_counts": counts})
    assert run_losses(result(steps=42, commands=42), sup, rec, False) == []
    counts[C.FUTURE.name] = counts[C.PREDICTIONS.name] = 0
    write_json_atomic(tmp_path / "run.mcap.recorder.json",
                      {"state": "closed", "gaps": [], "topic_counts": counts})
    lost = run_losses(result(steps=42, commands=42), sup, rec, False)
    assert len(lost) == 2 and all("has no message of" in x for x in lost)
    assert {C.FUTURE.name, C.PREDICTIONS.name} == {x.split(" of ")[1].split(",")[0] for x in lost}
    del sup.nodes["future_mask_node"], sup.nodes["trajectory_prediction_node"]
    assert run_losses(result(steps=42, commands=42), sup, rec, False) == []  # not in the run
    # a recording short of the run's commands (its first steps') is a loss too
    counts[C.COMMAND.name] = 30
    write_json_atomic(tmp_path / "run.mcap.recorder.json",
                      {"state": "closed", "gaps": [], "topic_counts": counts})
    lost = run_losses(result(steps=42, commands=42), sup, rec, False)
    assert lost == [f"the recording {rec} has 30 {C.COMMAND.name} messages of the run's 42"]
    counts[C.COMMAND.name] = 45  # 42 and 3 safe stops
    write_json_atomic(tmp_path / "run.mcap.recorder.json",
                      {"state": "closed", "gaps": [], "topic_counts": counts})
    assert run_losses(result(steps=42, commands=42), sup, rec, False) == []
