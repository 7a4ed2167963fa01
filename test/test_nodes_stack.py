"""The stack as separate processes over real DDS (loopback, a domain per test): a route driven in
lockstep to its end, recorded and read back by rosbags, parity with the offline environment,
and the faults (prediction node killed, bridge stopped, malformed inputs, recorder SIGKILLed)."""

from __future__ import annotations

import dataclasses
import json
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.launcher import run_stack, stack_env, start_node, stop_nodes, tail
from ros_helpers import make_policy, read_bag, ros_env, stamp

pytestmark = pytest.mark.slow  # every test here starts node processes (seconds to a minute)

HERE = Path(__file__).resolve().parent
SEED = 3
TIMEOUT = 400  # s, per stack run (generous: 2 busy cores)


@pytest.fixture(scope="module")
def policy(tmp_path_factory) -> Path:
    return make_policy(tmp_path_factory.mktemp("policy") / "test_graph.pt", "graph")


def commands_recorded(path: Path) -> int:
    """Commands in the recording so far, from its summary (the file is complete after every
    flush), without decoding the messages."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        ids = [c.id for c in summary.channels.values() if c.topic == C.COMMAND.name]
        return summary.statistics.channel_message_counts.get(ids[0], 0) if ids else 0
    except Exception:  # not there yet, or being rewritten just now
        return 0


def layers(msg) -> np.ndarray:
    return np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, -1).transpose(2, 0, 1)


def by_stamp(bag: dict, topic: str) -> dict[int, object]:
    return {stamp(m): m for _, m in bag[topic]}


@pytest.mark.slow
def test_stack_drives_a_route_to_its_end_with_the_offline_observation_and_actions(
        policy, tmp_path):
    rec = tmp_path / "run.mcap"
    # Generous waits: on busy cores a slow step must not turn into a fallback or a stop here.
    patient = {"planner_node": {"prediction_wait_s": 20.0, "input_timeout_s": 30.0}}
    result = run_stack(tmp_path / "run", policy=str(policy), town="town01", seed=SEED, routes=1,
                       record=rec, env=ros_env(), timeout_s=TIMEOUT, overrides=patient)
    assert result.bridge_exit == 0, tail(tmp_path / "run" / "sim_bridge_node.log")
    assert len(result.records) == 1 and result.records[0]["end_reason"]
    assert all(u["exit_code"] == 0 for u in result.usage.values()), result.usage

    bag = read_bag(rec)  # every message decodes with rosbags
    assert set(bag) == {t.name for t in C.TOPICS}
    steps = len(bag[C.EGO_STATE.name])
    assert steps == result.steps >= 10
    for t in (C.CLOCK, C.ODOMETRY, C.OBJECTS, C.STOP_LINES, C.CONTEXT_PAST, C.FUTURE, C.COMMAND,
              C.VIZ_OBJECTS, C.VIZ_FUTURE):
        assert len(bag[t.name]) == steps, t.name
    assert len(bag[C.PREDICTIONS.name]) == (steps + 3) // 4  # every_steps = 4
    assert len(bag[C.ROUTE_METRICS.name]) == 1 and len(bag[C.ROUTE.name]) >= 1
    assert not [m for _, m in bag[C.DIAGNOSTICS.name] if m.status[0].level > 0]
    assert steps == result.steps

    assert_offline_parity(policy, bag)


def assert_offline_parity(policy: Path, bag: dict, lag_steps: int | None = None) -> None:
    """The offline env with the same seed, builder and policy (its observation config's
    ``prediction.lag_steps`` set to the run's when given), step by step: every observation bit
    for bit, every command."""
    from gp3_ros.env.driving_env import DrivingEnv
    from gp3_ros.observation.builder import make_observation_builder
    from gp3_ros.policy import load_policy
    from gp3_ros.policy.observation import make_policy_builder
    from gp3_ros.world.world import load_world_config

    lp = load_policy(policy)
    ocfg = lp.observation_config
    if lag_steps is not None:
        ocfg = dataclasses.replace(ocfg, prediction=dataclasses.replace(ocfg.prediction,
                                                                        lag_steps=lag_steps))
    cfg = dataclasses.replace(load_world_config(), max_episode_steps=10 ** 9)
    env = DrivingEnv("town01", "regular", SEED, config=cfg, observation_builder=make_policy_builder(
        "town01", lp.prediction, ocfg))
    ego = sorted(by_stamp(bag, C.EGO_STATE.name))
    cp, fut, cmd = (by_stamp(bag, t.name) for t in (C.CONTEXT_PAST, C.FUTURE, C.COMMAND))
    objects, lines = by_stamp(bag, C.OBJECTS.name), by_stamp(bag, C.STOP_LINES.name)
    routes = [(stamp(m), m) for _, m in bag[C.ROUTE.name]]
    replay = make_observation_builder("town01", ocfg)
    ego_msgs = by_stamp(bag, C.EGO_STATE.name)
    try:
        obs, _ = env.reset(seed=SEED)
        for i, ns in enumerate(ego):
            ros_bev = np.concatenate([layers(cp[ns]), layers(fut[ns])])
            assert ros_bev.tobytes() == obs["bev"].tobytes(), f"observation of step {i}"
            # the contract is complete: a WorldState rebuilt from the messages draws the same
            route = max((r for r in routes if r[0] <= ns), key=lambda r: r[0])[1]
            replay.update(M.world_state_from_msgs(ego_msgs[ns], objects[ns], lines[ns], route))
            assert replay.context_past_layers().tobytes() == layers(cp[ns]).tobytes(), i
            action = lp.act(obs["bev"], obs["measurements"])
            assert (cmd[ns].vector.x, cmd[ns].vector.y) == (action[0], action[1]), f"step {i}"
            obs, *_ = env.step(action)
    finally:
        env.close()


@pytest.mark.slow
def test_a_run_with_prediction_lag_1_draws_the_offline_lag_1_observation(policy, tmp_path):
    """prediction.lag_steps = 1 for the run (the policy's config has 0): O_f of a prediction step
    is the previous prediction advanced 0.4 s in the stack as in the offline env, bit for bit."""
    rec = tmp_path / "run.mcap"
    patient = {"planner_node": {"prediction_wait_s": 20.0, "input_timeout_s": 30.0}}
    result = run_stack(tmp_path / "run", policy=str(policy), town="town01", seed=SEED,
                       max_steps=30, record=rec, env=ros_env(), timeout_s=TIMEOUT,
                       overrides=patient, lag_steps=1)
    assert result.bridge_exit == 0, tail(tmp_path / "run" / "sim_bridge_node.log")
    bag = read_bag(rec)
    assert len(bag[C.FUTURE.name]) == len(bag[C.EGO_STATE.name]) == 30
    assert not [m for _, m in bag[C.DIAGNOSTICS.name] if m.status[0].level > 0]
    assert_offline_parity(policy, bag, lag_steps=1)
    # and it is not the lag-0 observation (that differs from prediction step 4 on)
    with pytest.raises(AssertionError, match="observation of step"):
        assert_offline_parity(policy, bag, lag_steps=0)


@pytest.mark.slow
def test_killed_prediction_node_is_reported_respawned_and_the_planner_recovers(policy, tmp_path):
    """SIGKILL of the prediction node: the launcher reports it and starts it again; the planner
    drives on the fallback meanwhile and leaves it with a recovery status; each transition is one
    status, the rest 1 Hz of sim time; after the bridge stopped, the watchdog's safe stop."""
    rec = tmp_path / "fault.mcap"
    killed = {}
    said = []

    def kill_prediction_when_driving(nodes):
        if killed:
            return
        n = commands_recorded(rec)
        if n >= 12:
            node = next(x for x in nodes if x.name == "trajectory_prediction_node")
            node.proc.send_signal(signal.SIGKILL)
            killed["after"] = n

    steps = 300
    result = run_stack(tmp_path / "run", policy=str(policy), town="town01", seed=SEED + 1,
                       max_steps=steps, record=rec, env=ros_env(), timeout_s=TIMEOUT,
                       on_sample=kill_prediction_when_driving, sample_s=0.2, linger_s=4.0,
                       say=said.append,
                       overrides={"recorder_node": {"flush_interval_s": 0.2},
                                  "trajectory_prediction_node": {"respawn": True,
                                                                 "respawn_delay": 0.2},
                                  "planner_node": {"input_timeout_s": 1.0,
                                                   "prediction_wait_s": 0.3}})
    assert killed, "the stack never got going"
    assert result.bridge_exit == 0 and result.steps == steps  # the planner kept commanding
    exits = [e for e in result.node_events if e["event"] == "exited"]
    assert [(e["node"], e["signal"], e["exit_code"], e["respawn"]) for e in exits] == [
        ("trajectory_prediction_node", "SIGKILL", None, True)]
    assert exits[0]["sim_time_s"] > 0 and exits[0]["wall_time"]
    assert [e["node"] for e in result.node_events if e["event"] == "respawned"] == [
        "trajectory_prediction_node"]
    assert any("trajectory_prediction_node" in line and "SIGKILL" in line for line in said)
    assert json.loads((tmp_path / "run" / "node_events.json").read_text()) == \
        result.node_events
    assert result.lost == [] and result.usage["trajectory_prediction_node"]["restarts"] == 1

    bag = read_bag(rec)
    planner = [(stamp(m), m.status[0]) for _, m in bag[C.DIAGNOSTICS.name]
               if m.status[0].name == "gp3/planner_node"]
    messages = [s.message for _, s in planner]
    entered = [i for i, m in enumerate(messages) if m.startswith("O_f missing")
               and (i == 0 or messages[i - 1] != m)]
    assert entered and planner[entered[0]][1].level == 1
    back = [i for i, m in enumerate(messages) if m == "predictions are back: driving"]
    assert back and back[0] > entered[0], messages  # resumed, and said so
    values = {kv.key: kv.value for kv in planner[-1][1].values}
    assert int(values["fallback_steps"]) > 0 and int(values["recoveries"]) >= 1
    # 1 Hz of sim time plus the transitions, never one per step on the fallback
    transitions = sum(1 for i in range(1, len(messages)) if messages[i] != messages[i - 1]) + 1
    assert len(planner) <= steps * 0.1 + transitions + 2
    on_fallback = [m for m in messages if m.startswith("O_f missing")]
    assert len(on_fallback) < int(values["fallback_steps"])
    commands = bag[C.COMMAND.name]
    last_state = max(stamp(m) for _, m in bag[C.EGO_STATE.name])
    driven = [m for _, m in commands if stamp(m) <= last_state]
    assert len({stamp(m) for m in driven}) == steps  # one command per step, fallback or not
    # After the bridge stopped (max_steps), the planner's watchdog commands a safe stop.
    stops = [m for _, m in commands if (m.vector.x, m.vector.y) == (-1.0, 0.0)]
    assert stops, "no safe stop after the bridge stopped"
    assert any(s.level == 2 and s.message.startswith("safe stop: no ego state")
               for _, s in planner)


@pytest.mark.slow
def test_realtime_mode_steps_on_the_wall_clock_with_the_latest_command(policy, tmp_path):
    """Behaviour only: how many steps the planner keeps up with depends on the machine's load
    (``gp3 bench stack --mode realtime`` measures that as deadline misses)."""
    rec = tmp_path / "rt.mcap"
    result = run_stack(tmp_path / "run", policy=str(policy), town="town01", seed=SEED,
                       max_steps=40, mode="realtime", record=rec, env=ros_env(),
                       timeout_s=TIMEOUT)
    assert result.bridge_exit == 0 and result.steps == 40
    bag = read_bag(rec)
    states = sorted(stamp(m) for _, m in bag[C.EGO_STATE.name])
    assert len(states) == 40 and states == sorted(set(states))
    commands = {stamp(m) for _, m in bag[C.COMMAND.name]}
    assert commands <= set(states) and commands  # commands only for published steps
    # every step either got its own command before the next tick or is a deadline miss
    assert result.commands + result.deadline_misses == 40
    assert result.commands == len(result.latency_ms)
    futures = [stamp(m) for _, m in bag[C.FUTURE.name]]
    assert futures and set(futures) <= set(states)  # O_f from the newest prediction (latest)


@pytest.mark.slow
def test_malformed_inputs_are_rejected_with_a_reason_and_nothing_crashes(policy, tmp_path):
    env = stack_env(ros_env())
    params = tmp_path / "nodes.yaml"
    from gp3_ros.core.config import to_dict
    from gp3_ros.nodes.settings import load_nodes_config

    import yaml

    cfg = to_dict(load_nodes_config())
    cfg["planner_node"]["ros__parameters"]["policy"] = str(policy)
    cfg["trajectory_prediction_node"]["ros__parameters"]["predictor"] = "cv"
    params.write_text(yaml.safe_dump(cfg))
    names = ["trajectory_prediction_node", "future_mask_node", "planner_node"]
    nodes = [start_node(n, params, tmp_path, env) for n in names]
    try:
        out = subprocess.run([sys.executable, str(HERE / "ros_inject.py")], env=env,
                             capture_output=True, text=True, timeout=240)
        assert out.returncode == 0, out.stderr[-3000:]
        seen = json.loads(out.stdout)
        alive = {n.name: n.proc.poll() is None for n in nodes}
    finally:
        stop_nodes(nodes)
    assert all(alive.values()), {n.name: tail(n.log) for n in nodes}
    text = "\n".join(f"{d['name']}: {d['message']}" for d in seen)
    for node, reason in (("trajectory_prediction_node", "non-finite"),
                         ("trajectory_prediction_node", "unknown object class 9"),
                         ("future_mask_node", "frame_id 'odom'"),
                         ("planner_node", "expected 8UC15"),
                         ("planner_node", "bytes with step")):
        assert any(d["name"] == f"gp3/{node}" and reason in d["message"] for d in seen), \
            f"{node}: {reason!r} not in\n{text}"
    assert all(n.proc.returncode == 0 for n in nodes), [n.proc.returncode for n in nodes]


@pytest.mark.slow
def test_recorder_killed_leaves_a_file_rosbags_reads(tmp_path):
    """The bridge alone in real time publishes; the recorder gets SIGKILL mid-run."""
    from gp3_ros.core.config import to_dict
    from gp3_ros.nodes.settings import load_nodes_config

    import yaml

    rec = tmp_path / "killed.mcap"
    cfg = to_dict(load_nodes_config())
    b = cfg["sim_bridge_node"]["ros__parameters"]
    b.update(mode="realtime", rate_hz=20.0, max_steps=400, seed=SEED,
             await_matched=["/clock=1", "/gp3/ego/state=1"], await_publishers=["/clock=1"])
    r = cfg["recorder_node"]["ros__parameters"]
    r.update(output=str(rec), flush_interval_s=0.2)
    params = tmp_path / "nodes.yaml"
    params.write_text(yaml.safe_dump(cfg))
    env = stack_env(ros_env())
    recorder = start_node("recorder_node", params, tmp_path, env)
    bridge = start_node("sim_bridge_node", params, tmp_path, env)
    import time

    try:
        count, deadline = 0, time.monotonic() + 240
        while count < 20 and time.monotonic() < deadline and bridge.proc.poll() is None:
            time.sleep(0.3)
            try:
                count = len(read_bag(rec).get(C.CLOCK.name, []))
            except Exception:
                continue
        recorder.proc.send_signal(signal.SIGKILL)
        recorder.proc.wait(30)
    finally:
        stop_nodes([bridge, recorder])
    assert count >= 20, tail(bridge.log)
    bag = read_bag(rec)  # no footer written by the recorder: still a complete MCAP
    assert len(bag[C.CLOCK.name]) >= count
    assert len(bag[C.EGO_STATE.name]) >= count - 1
    assert recorder.proc.returncode == -signal.SIGKILL


@pytest.mark.slow
def test_gp3_stack_ctrl_c_stops_every_node_and_closes_the_recording(policy, tmp_path):
    import os
    import time

    from mcap.reader import make_reader

    rec, run_dir = tmp_path / "ctrl_c.mcap", tmp_path / "run"
    # more routes than it drives before the interrupt (the test policy crashes within 16 steps)
    cmd = [str(Path(sys.executable).with_name("gp3")), "stack", "--checkpoint", str(policy),
           "--routes", "1000", "--seed", str(SEED), "--record", str(rec), "--run-dir",
           str(run_dir), "--json"]
    # SIGINT as a terminal delivers it, also where this suite runs with SIGINT ignored (a
    # background job): Python then installs no KeyboardInterrupt handler in the child
    proc = subprocess.Popen(cmd, env=ros_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline, n = time.monotonic() + 300, 0
        while n < 10 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.5)
            n = commands_recorded(rec)
        proc.send_signal(signal.SIGINT)  # what Ctrl-C sends
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:  # a failed stop: no node may outlive the test
            proc.kill()
            pids = run_dir / "pids.json"
            for pid in (json.loads(pids.read_text()).values() if pids.is_file() else ()):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
    assert n >= 10, err[-2000:]
    assert proc.returncode == 130, err[-2000:]
    assert json.loads(out)["routes"] is not None and "interrupted" in err
    for name, pid in json.loads((run_dir / "pids.json").read_text()).items():
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    with open(rec, "rb") as f:  # closed by the recorder itself: the rosbag2 metadata is there
        assert "rosbag2" in {m.name for m in make_reader(f).iter_metadata()}
    assert len(read_bag(rec)[C.COMMAND.name]) >= n


SHIPPED_PARAMS = str(HERE.parent / "config" / "nodes.yaml")


@pytest.mark.parametrize("node,args,expected", [
    # the shipped config/nodes.yaml is a ROS parameter file: it parses, the override is refused
    ("sim_bridge", ["--params-file", SHIPPED_PARAMS, "-p", "density:=foggy"],
     "density = 'foggy' must be one of"),
    ("planner", ["-p", "prediction_wait_s:=5.0"], "prediction_wait_s = 5.0 must be below"),
    ("future_mask", ["-p", "match:=3"], "parameter match"),
    ("recorder", ["--params-file", SHIPPED_PARAMS, "-p", "flush_interval_s:=0.0"],
     "flush_interval_s = 0.0 is out of range"),
])
@pytest.mark.slow
def test_a_bad_parameter_is_refused_at_start_in_one_line(node, args, expected):
    out = subprocess.run([sys.executable, "-m", f"gp3_ros.nodes.{node}", "--ros-args"] + args,
                         env=ros_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0], out.stderr


@pytest.mark.slow
def test_every_node_answers_help_without_a_ros_graph():
    for node in ("sim_bridge", "trajectory_prediction", "future_mask", "planner", "recorder"):
        out = subprocess.run([sys.executable, "-m", f"gp3_ros.nodes.{node}", "--help"],
                             env={**ros_env(), "ROS_DOMAIN_ID": "232"},  # invalid: no graph
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and "usage:" in out.stdout and "ROS parameters" in out.stdout


def test_killed_recorder_is_respawned_and_the_run_reports_the_missing_span(policy, tmp_path):
    """The recorder gets SIGKILL mid-run: the launcher reports it, starts it again (it continues
    into a new file of the same recording), reads the missing span from the recording's state
    and says the run lost it."""
    rec = tmp_path / "gap.mcap"
    killed = {}

    def kill_recorder_when_driving(nodes):
        if not killed and commands_recorded(rec) >= 15:
            node = next(x for x in nodes if x.name == "recorder_node")
            node.proc.send_signal(signal.SIGKILL)
            killed["pid"] = node.proc.pid

    result = run_stack(tmp_path / "run", policy=str(policy), town="town01", seed=SEED + 2,
                       max_steps=200, record=rec, env=ros_env(), timeout_s=TIMEOUT,
                       on_sample=kill_recorder_when_driving, sample_s=0.2, linger_s=2.0,
                       say=lambda line: None,
                       overrides={"recorder_node": {"flush_interval_s": 0.2,
                                                    "respawn_delay": 0.2},
                                  "planner_node": {"prediction_wait_s": 20.0,
                                                   "input_timeout_s": 30.0}})
    assert killed and result.bridge_exit == 0 and result.steps == 200
    kinds = [(e["node"], e["event"]) for e in result.node_events]
    assert ("recorder_node", "exited") in kinds and ("recorder_node", "respawned") in kinds
    assert ("recorder_node", "recording_gap") in kinds and kinds[-1] == ("-", "lost")
    assert len(result.lost) == 1 and "misses a span" in result.lost[0]
    assert result.usage["recorder_node"]["restarts"] == 1
