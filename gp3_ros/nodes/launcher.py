"""Start the stack's nodes as separate processes, supervise them and stop them cleanly (no rclpy).

``gp3 stack``, ``gp3 bench stack`` and the tests use :func:`run_stack`: it resolves the policy
(which O_f and which observation config it was trained with), writes one ROS parameter file for
every node of the run (``<run_dir>/nodes.yaml``: config/nodes.yaml with the run's values), starts
the recorder, prediction, future-mask and planner nodes and then the bridge (which waits until
all of them are subscribed), supervises them while the bridge drives (a
:class:`~gp3_ros.nodes.supervisor.Supervisor`: an exit is reported at once and recorded in
``node_events``; a node with ``respawn`` starts again), then stops the others with SIGINT (the
recorder closes its file), escalating to SIGTERM / SIGKILL after a grace time. ``compose=True``
runs every node in one process and one executor instead (``gp3_ros.nodes.container``). CPU time
and resident memory of every node are sampled from /proc while it runs. What the run lost
(a recording with a missing span, a planner that never drove, a node that stayed down) is in
:attr:`StackResult.lost`; ``gp3 stack`` then exits 1.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import yaml

from gp3_ros.core.config import from_dict, to_dict
from gp3_ros.core.console import log
from gp3_ros.core.errors import Gp3Error, InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.core.paths import config_dir
from gp3_ros.nodes import contract as C
from gp3_ros.nodes.settings import NodesConfig, load_nodes_config
from gp3_ros.nodes.sim_clock import read_sim_clock
from gp3_ros.nodes.supervisor import RespawnPolicy, Supervisor, wall_time_iso

NODE_MODULES = {"sim_bridge_node": "gp3_ros.nodes.sim_bridge",
                "trajectory_prediction_node": "gp3_ros.nodes.trajectory_prediction",
                "future_mask_node": "gp3_ros.nodes.future_mask",
                "planner_node": "gp3_ros.nodes.planner",
                "recorder_node": "gp3_ros.nodes.recorder"}
#: the one process of a composed run (every node in one executor)
CONTAINER = "gp3_container"
_PAGE = os.sysconf("SC_PAGE_SIZE")
_TICK = os.sysconf("SC_CLK_TCK")


#: glibc malloc of the node processes (unless set): blocks up to 16 MiB come from the heap and
#: freed memory stays there, instead of a fresh mmap per large block. Every layer image a node
#: sends or receives is several such blocks (serialised, deserialised, the Python array); fresh
#: pages cost a page fault each (374 a 553 KB message, measured): 1.2 ms of CPU per received
#: image (2.8 -> 1.6 ms a message in rclpy, docs/ros.md "Speed").
MALLOC_ENV = {"MALLOC_MMAP_THRESHOLD_": str(16 * 2 ** 20),
              "MALLOC_TRIM_THRESHOLD_": str(64 * 2 ** 20)}


def stack_env(base: dict | None = None) -> dict:
    """The environment of the nodes: the Fast DDS profile with a shared-memory segment large
    enough for the layer images and :data:`MALLOC_ENV` (each unless set), unbuffered logs."""
    env = dict(os.environ if base is None else base)
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(config_dir() / "fastdds_shm.xml"))
    for key, value in MALLOC_ENV.items():
        env.setdefault(key, value)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@dataclass
class NodeProcess:
    name: str
    proc: subprocess.Popen
    log: Path
    cpu_s: float = 0.0
    rss_mb_max: float = 0.0
    started: float = field(default_factory=time.monotonic)
    ended: float | None = None
    scheduler: str = ""  # of its main thread when last sampled: "fifo <priority>" or "other"

    def sample(self) -> None:
        """CPU seconds, resident MB and scheduler from /proc (kept when the process is gone)."""
        try:
            stat = Path(f"/proc/{self.proc.pid}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            self.cpu_s = (int(fields[11]) + int(fields[12])) / _TICK
            rss = int(fields[21]) * _PAGE / 2 ** 20
            self.rss_mb_max = max(self.rss_mb_max, rss)
            self.scheduler = scheduler_name(int(fields[38]), int(fields[37]))
        except (OSError, ValueError, IndexError):
            pass

    def usage(self) -> dict:
        wall = (self.ended or time.monotonic()) - self.started
        return {"cpu_s": round(self.cpu_s, 3), "cpu_share": round(self.cpu_s / max(wall, 1e-9), 4),
                "rss_mb": round(self.rss_mb_max, 1), "exit_code": self.proc.returncode,
                "scheduler": self.scheduler}


def scheduler_name(policy: int, rt_priority: int) -> str:
    """/proc/<pid>/stat's policy and rt_priority as ``"fifo 10"``, ``"rr 5"`` or ``"other"``."""
    policy &= ~getattr(os, "SCHED_RESET_ON_FORK", 0)
    kind = {getattr(os, "SCHED_FIFO", 1): "fifo", getattr(os, "SCHED_RR", 2): "rr"}.get(policy)
    return f"{kind} {rt_priority}" if kind else "other"


def start_node(name: str, params_file: Path, log_dir: Path, env: dict,
               extra_ros_args: list[str] | None = None, nice: int = 0, append: bool = False,
               module: str | None = None, args: list[str] | None = None,
               realtime: int = 0) -> NodeProcess:
    """Start node ``name`` (``python -m <its module>``) with the run's parameter file; its output
    goes to ``<log_dir>/<name>.log`` (appended to for a respawn). ``realtime`` > 0: the process
    starts SCHED_FIFO at that priority (where permitted; the node applies its own
    ``realtime_priority`` to all its threads once it is up in any case)."""
    log = log_dir / f"{name}.log"
    out = open(log, "a" if append else "w")
    if append:
        out.write(f"\n---- {name} started again ----\n")
        out.flush()
    cmd = ([sys.executable, "-m", module or NODE_MODULES[name]] + list(args or [])
           + ["--ros-args", "--params-file", str(params_file)] + list(extra_ros_args or []))
    proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True, preexec_fn=_child_setup(nice, realtime))
    out.close()
    return NodeProcess(name, proc, log)


def _child_setup(nice: int, realtime: int = 0) -> Callable[[], None]:
    def setup() -> None:
        _default_sigint()
        if nice:
            os.nice(nice)
            set_autogroup_nice(nice)
        if realtime > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(realtime))
            except OSError:
                pass  # not permitted: the node says so when it applies realtime_priority
    return setup


def set_autogroup_nice(nice: int, pid: int = 0) -> bool:
    """The niceness of ``pid``'s session as a whole (kernel autogroup; 0: this process). Each
    node is started in a session of its own, and where autogroup is on (the default of most
    distributions) CFS shares the CPU between sessions first: a process's own nice then only
    weighs against its own session, so a node's ``nice`` yields nothing to the other nodes
    unless its session gets it too. False where there is no autogroup (nothing to do)."""
    try:
        with open(f"/proc/{pid or 'self'}/autogroup", "w") as f:
            f.write(str(int(nice)))
        return True
    except OSError:
        return False


def _default_sigint() -> None:
    """In a node's process before it runs: SIGINT back to its default, so that the SIGINT of
    :func:`stop_nodes` shuts the node down even where the launcher itself was started with
    SIGINT ignored (a background job of a shell), which a child would otherwise inherit."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def stop_nodes(nodes: list[NodeProcess], grace_s: float = 15.0) -> None:
    """SIGINT (each node shuts down and closes what it holds), then SIGTERM, then SIGKILL."""
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        alive = [n for n in nodes if n.proc.poll() is None]
        if not alive:
            break
        for n in alive:
            n.sample()
            try:
                n.proc.send_signal(sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(n.proc.poll() is None for n in alive):
            time.sleep(0.05)
    for n in nodes:
        if n.ended is None:
            n.ended = time.monotonic()


@dataclass
class StackResult:
    records: list[dict]
    latency_ms: list[float]
    steps: int
    usage: dict[str, dict]
    run_dir: Path
    bridge_exit: int | None
    interrupted: bool = False
    node_events: list[dict] = field(default_factory=list)
    lost: list[str] = field(default_factory=list)  # what the run was asked for and lost
    commands: int = 0  # steps whose own command reached the bridge
    deadline_misses: int = 0  # realtime: steps stepped without their own command


#: what each node subscribes to (the recorder: the topics it records)
SUBSCRIBES = {"sim_bridge_node": (C.COMMAND.name,),
              "trajectory_prediction_node": (C.EGO_STATE.name, C.OBJECTS.name),
              "future_mask_node": (C.EGO_STATE.name, C.PREDICTIONS.name),
              "planner_node": (C.EGO_STATE.name, C.OBJECTS.name, C.CONTEXT_PAST.name,
                               C.FUTURE.name)}


def publishes(node: str) -> list[str]:
    """The contract topics ``node`` publishes (every node its status on /diagnostics)."""
    return [t.name for t in C.TOPICS if t.publisher in (node, "-")]


def await_matched_lists(nodes: list[str], recorded: list[str] = ()) -> dict[str, list[str]]:
    """Each node's ``await_matched`` for a run of ``nodes``: for every topic it publishes, the
    number of the run's other nodes that subscribe to it (the recorder to the ``recorded``
    topics). Each node then takes no input before its publishers have matched them all, so no
    subscriber misses a node's first message: with the graph's counts alone, a recorder slow to
    discover the planner under load missed the first 42, 52 and 47 commands of 300 in three
    fresh-clone CI runs."""
    subs = {n: set(SUBSCRIBES.get(n, ())) for n in nodes}
    if "recorder_node" in subs:
        subs["recorder_node"] = set(recorded)
    out = {}
    for n in nodes:
        counts = {t: sum(t in subs[m] for m in nodes if m != n) for t in publishes(n)}
        out[n] = [f"{t}={k}" for t, k in counts.items() if k]
    return out


def await_publishers_list(nodes: list[str]) -> list[str]:
    """The bridge's ``await_publishers``: the others' outputs of a step, in the graph."""
    return [f"{t.name}=1" for t in (C.COMMAND, C.PREDICTIONS, C.FUTURE) if t.publisher in nodes]


def write_run_config(run_dir: Path, cfg: NodesConfig) -> Path:
    return write_atomic(run_dir / "nodes.yaml", yaml.safe_dump(to_dict(cfg), sort_keys=False))


def policy_inputs(policy: str, run_dir: Path, lag_steps: int | None = None
                  ) -> tuple[str, Path]:
    """(prediction mode, path of the run's observation.yaml): the one the policy was trained
    with, its ``prediction.lag_steps`` set to ``lag_steps`` when given (which prediction O_f
    draws: a choice of the run, validated against the horizon like any observation config)."""
    # cv2 (via gp3_ros.policy): loaded on first use, not at import
    from gp3_ros.policy import load_policy

    lp = load_policy(policy)
    ocfg = to_dict(lp.observation_config)
    if lag_steps is not None:
        ocfg["prediction"]["lag_steps"] = int(lag_steps)
        from_dict(type(lp.observation_config), ocfg, "observation")  # check_cadence at once
    path = write_atomic(run_dir / "observation.yaml", yaml.safe_dump(ocfg, sort_keys=False))
    return lp.prediction, path


def prepare_run(run_dir: str | Path, *, policy: str = "gp3", town: str | None = None,
                net: str | None = None, density: str = "regular", seed: int = 0, routes: int = 0,
                max_steps: int = 0, mode: str = "lockstep", record: str | Path | None = None,
                nodes_config: str | Path | None = None, overrides: dict | None = None,
                lag_steps: int | None = None) -> tuple[Path, list[str]]:
    """Write ``<run_dir>/nodes.yaml`` (one ROS parameter file for every node of the run) and
    return it with the node names to start (the bridge last). ``gp3 stack`` and
    launch/gp3_stack.launch.py both use it. ``lag_steps``: the run's ``prediction.lag_steps``
    (default: the policy's observation config's; see :func:`policy_inputs`)."""
    if routes <= 0 and max_steps <= 0:
        raise InputError("the stack needs routes >= 1 or max_steps >= 1 to know when to stop")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    prediction, obs_yaml = policy_inputs(policy, run_dir, lag_steps)
    cfg = load_nodes_config(nodes_config)
    names = ["trajectory_prediction_node", "future_mask_node", "planner_node"]
    if record:
        names.insert(0, "recorder_node")
    bridge = dict(town=town or cfg.sim_bridge_node.ros__parameters.town, net=net or "",
                  density=density, seed=int(seed), routes=int(routes), max_steps=int(max_steps),
                  mode=mode, observation_config=str(obs_yaml),
                  routes_out=str(run_dir / "routes.json"),
                  await_publishers=await_publishers_list(names),
                  clock_out=str(run_dir / "sim_clock"))
    values = {"sim_bridge_node": bridge,
              "trajectory_prediction_node": dict(predictor=prediction,
                                                 observation_config=str(obs_yaml)),
              "future_mask_node": dict(observation_config=str(obs_yaml),
                                       match="exact" if mode == "lockstep" else "latest"),
              "planner_node": dict(policy=str(policy), observation_config=str(obs_yaml))}
    if record:
        values["recorder_node"] = dict(output=str(record))
    for node, extra in (overrides or {}).items():
        values.setdefault(node, {}).update(extra)
    for node, vals in values.items():
        section = getattr(cfg, node).ros__parameters
        setattr(getattr(cfg, node), "ros__parameters", dataclasses.replace(section, **vals))
    cfg = from_dict(NodesConfig, to_dict(cfg))  # the run's values are validated here too
    names = names + ["sim_bridge_node"]
    from gp3_ros.recording import select_topics  # mcap: loaded on first use, not at import

    r = cfg.recorder_node.ros__parameters
    recorded = select_topics([t.name for t in C.TOPICS], r.topics, [r.exclude]) if record else []
    for node, wanted in await_matched_lists(names, recorded).items():
        if "await_matched" not in (overrides or {}).get(node, {}):
            section = getattr(cfg, node).ros__parameters
            setattr(getattr(cfg, node), "ros__parameters",
                    dataclasses.replace(section, await_matched=wanted))
    return write_run_config(run_dir, cfg), names


def respawn_policies(cfg: NodesConfig, names: list[str]) -> dict[str, RespawnPolicy]:
    out = {}
    for n in names:
        p = getattr(cfg, n).ros__parameters
        out[n] = RespawnPolicy(bool(getattr(p, "respawn", False)),
                               float(getattr(p, "respawn_delay", 0.0)))
    return out


def run_stack(run_dir: str | Path, *, env: dict | None = None, timeout_s: float | None = None,
              on_route: Callable[[dict], None] | None = None,
              on_sample: Callable[[list[NodeProcess]], None] | None = None,
              sample_s: float = 0.5, linger_s: float = 1.0, compose: bool = False,
              say: Callable[[str], None] = log, **run) -> StackResult:
    """Drive ``routes`` routes (or ``max_steps`` steps) with the nodes as processes (``run``:
    the keyword arguments of :func:`prepare_run`). ``on_sample(nodes)`` is called every
    ``sample_s`` while the bridge runs (the nodes now running); the other nodes are stopped
    ``linger_s`` after it ended (default 1 s: the messages of the bridge's last step still reach
    the recorder; with none, a realtime run's recording once missed its last ego state). Exits
    are checked every 0.1 s and reported with ``say`` (stderr)."""
    run_dir = Path(run_dir)
    params, names = prepare_run(run_dir, **run)
    cfg = load_nodes_config(params)
    routes_out = run_dir / "routes.json"
    events_path = run_dir / "node_events.json"
    for stale in (routes_out, events_path, run_dir / "sim_clock"):
        if stale.exists():
            stale.unlink()
    env = stack_env(env)

    def nice_of(name: str) -> int:
        return int(getattr(getattr(cfg, name).ros__parameters, "nice", 0))

    def realtime_of(name: str) -> int:
        return int(getattr(getattr(cfg, name).ros__parameters, "realtime_priority", 0))

    if compose:
        def start(name: str, restart: bool) -> NodeProcess:
            return start_node(CONTAINER, params, run_dir, env, append=restart,
                              module="gp3_ros.nodes.container", args=["--nodes", ",".join(names)])
        order, bridge_name = [CONTAINER], CONTAINER
        policies = {CONTAINER: RespawnPolicy(False)}
    else:
        def start(name: str, restart: bool) -> NodeProcess:
            # a node joining a running stack starts at its priority: the others (SCHED_FIFO,
            # lockstep as fast as they can) would otherwise starve its start-up
            return start_node(name, params, run_dir, env, nice=nice_of(name), append=restart,
                              realtime=realtime_of(name) if restart else 0)
        order, bridge_name = names, "sim_bridge_node"
        policies = respawn_policies(cfg, names[:-1])

    def sim_time() -> float | None:
        got = read_sim_clock(run_dir / "sim_clock")
        return None if got is None else got[0] / 1e9

    sup = Supervisor(policies, start, sim_time, say, events_path, ends_run=bridge_name)
    for n in order:
        sup.start(n)

    def current() -> list[NodeProcess]:
        return list(sup.nodes.values())

    all_procs: list[NodeProcess] = list(current())
    write_atomic(run_dir / "pids.json", json.dumps({n.name: n.proc.pid for n in all_procs}))
    interrupted = False
    seen = 0
    t0 = time.monotonic()
    next_sample = 0.0
    bridge = sup.nodes[bridge_name]
    try:
        while bridge.proc.poll() is None:
            for ev in sup.poll():
                if ev["event"] == "respawned":
                    all_procs.append(sup.nodes[ev["node"]])
                    write_atomic(run_dir / "pids.json",
                                 json.dumps({n.name: n.proc.pid for n in current()}))
            now = time.monotonic()
            if now >= next_sample:
                next_sample = now + sample_s
                for n in current():
                    n.sample()
                if on_route is not None:
                    got = _read_routes(routes_out)
                    for r in got.get("routes", [])[seen:]:
                        on_route(r)
                    seen = len(got.get("routes", []))
                if on_sample is not None:
                    on_sample(current())
            for n in current():
                if n is not bridge and n.proc.poll() == 2 and not sup.restarts.get(n.name):
                    # a bad parameter or input: the run cannot work
                    raise InputError(f"{n.name}: {tail(n.log, 1).strip() or 'exit code 2'}")
            if timeout_s is not None and now - t0 > timeout_s:
                raise TimeoutError(f"the stack did not finish within {timeout_s} s")
            time.sleep(0.1)
        bridge.ended = time.monotonic()
        sup.poll()  # an exit in the last 0.1 s is still an event
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if not interrupted and bridge.proc.returncode not in (0, None):
            sup.poll()  # the bridge's own failure is an event too
        sup.stop()
        stop_nodes([bridge])
        others = [n for n in current() if n is not bridge]
        end = time.monotonic() + (0.0 if interrupted else linger_s)
        while time.monotonic() < end:
            for n in others:
                n.sample()
            time.sleep(min(sample_s, max(0.0, end - time.monotonic())))
        stop_nodes(others)
    got = _read_routes(routes_out)
    if on_route is not None:
        for r in got.get("routes", [])[seen:]:
            on_route(r)
    usage = {n.name: n.usage() for n in current()}
    for name in usage:
        usage[name]["restarts"] = sup.restarts.get(name, 0)
    result = StackResult(got.get("routes", []), got.get("latency_ms", []), got.get("steps", 0),
                         usage, run_dir, bridge.proc.returncode, interrupted,
                         list(sup.events), [], int(got.get("commands", len(got.get(
                             "latency_ms", [])))), int(got.get("deadline_misses", 0)))
    result.lost = run_losses(result, sup, record=run.get("record"), composed=compose)
    if result.lost:
        sup.add_event({"node": "-", "event": "lost", "lost": list(result.lost),
                       "wall_time": None, "sim_time_s": None, "run_time_s": None})
        result.node_events = list(sup.events)
    return result


def run_losses(result: StackResult, sup: Supervisor, record: str | Path | None,
               composed: bool) -> list[str]:
    """What the run was asked for and did not get (``gp3 stack`` exits 1 when any)."""
    lost = []
    if result.interrupted:
        return lost
    if result.steps > 0 and result.commands == 0:
        lost.append("the planner never drove: no step got its command")
    if composed:
        return lost
    for name in sup.down_at_end():
        if name == "recorder_node":
            continue
        ev = sup.exits_of(name)[-1]
        lost.append(f"{name} exited at sim {ev['sim_time_s']} s and was not running at the end")
    if record:
        gaps = recording_gaps(record)
        for gap in gaps:
            sup.add_event({"node": "recorder_node", "event": "recording_gap", **gap,
                           "wall_time": None, "sim_time_s": None, "run_time_s": None})
        for ev in sup.exits_of("recorder_node"):
            back = [e for e in sup.events if e["node"] == "recorder_node"
                    and e["event"] == "respawned" and e["run_time_s"] >= ev["run_time_s"]]
            if not back:
                lost.append(f"the recording {record} stopped early: recorder_node exited at "
                            f"sim {ev['sim_time_s']} s and was not restarted")
        for gap in gaps:
            lost.append(f"the recording {record} misses a span: {gap['words']}")
        for topic in silent_topics(record, set(sup.nodes), result.steps):
            lost.append(f"the recording {record} has no message of {topic}, which the run "
                        "published (the recorder never matched its publisher)")
        if not gaps and not sup.exits_of("recorder_node"):
            for topic, (got, sent) in short_topics(record, set(sup.nodes), result).items():
                lost.append(f"the recording {record} has {got} {topic} messages of the "
                            f"run's {sent}")
        if not gaps and sup.exits_of("recorder_node") and \
                any(e["event"] == "respawned" and e["node"] == "recorder_node"
                    for e in sup.events):
            lost.append(f"the recording {record} misses a span: recorder_node exited and "
                        "was restarted (its recording state names no gap)")
    return lost


def silent_topics(record: str | Path, nodes: set[str], steps: int) -> list[str]:
    """The per-step topics of the run's nodes that its recording holds no message of, going by
    the counts in the recorder's state file (none when it has none). Under heavy load a
    recorder once matched neither the prediction node's nor the future-mask node's publishers
    (DDS discovery between those participants incomplete) and recorded 0 of 42 steps of them,
    while the stack drove on."""
    from gp3_ros.recording import read_state

    if steps < 10:
        return []
    try:
        counts = (read_state(record) or {}).get("topic_counts")
    except Gp3Error:
        return []  # recording_gaps says it is unreadable
    if not counts:
        return []
    each_step = {"sim_bridge_node": [C.EGO_STATE, C.OBJECTS, C.CONTEXT_PAST],
                 "planner_node": [C.COMMAND], "future_mask_node": [C.FUTURE],
                 "trajectory_prediction_node": [C.PREDICTIONS]}
    return [t.name for n, topics in each_step.items() if n in nodes for t in topics
            if counts.get(t.name, 0) == 0]


def short_topics(record: str | Path, nodes: set[str], result: StackResult
                 ) -> dict[str, tuple[int, int]]:
    """``{topic: (recorded, sent)}`` for the topics of which a recording whose recorder ran
    throughout holds fewer messages than the run sent: one ego state a step, and a command for
    every step whose command reached the bridge (the planner sends one more for each safe stop,
    so this finds the losses the safe stops do not outnumber)."""
    from gp3_ros.recording import read_state

    try:
        counts = (read_state(record) or {}).get("topic_counts")
    except Gp3Error:
        return {}
    if not counts:
        return {}
    sent = {C.EGO_STATE.name: result.steps if "sim_bridge_node" in nodes else 0,
            C.COMMAND.name: result.commands if "planner_node" in nodes else 0}
    return {t: (counts.get(t, 0), n) for t, n in sent.items() if 0 < counts.get(t, 0) < n}


def recording_gaps(record: str | Path) -> list[dict]:
    """The missing spans the recorder wrote in its recording's state file (gp3_ros.recording:
    a recorder continuing a dead one's recording records the span from the last message flushed
    to its own first one), each with ``words`` for the report."""
    # mcap (via gp3_ros.recording): loaded on first use, not at import
    from gp3_ros.recording import read_state

    try:
        state = read_state(record) or {}
    except Gp3Error as e:
        return [{"words": f"its recording state is unreadable ({e})"}]
    out = []
    for gap in state.get("gaps", []):
        start, end = gap.get("start_ns"), gap.get("end_ns")

        def when(ns):
            return "an unknown time" if ns is None else wall_time_iso(ns / 1e9)
        words = (f"log time {when(start)} .. {when(end) if end is not None else 'the end'}"
                 + (f" ({gap['duration_s']} s)" if gap.get("duration_s") is not None else "")
                 + f", between {gap.get('after_file')} and {gap.get('before_file')}")
        out.append({**gap, "words": words})
    return out


def _read_routes(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def tail(path: Path, lines: int = 20) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""
