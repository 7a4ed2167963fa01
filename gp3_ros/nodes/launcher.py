"""Start the stack's nodes as separate processes and stop them cleanly (no rclpy here).

``gp3 stack``, ``gp3 bench stack`` and the tests use :func:`run_stack`: it resolves the policy
(which O_f and which observation config it was trained with), writes one ROS parameter file for
every node of the run (``<run_dir>/nodes.yaml``: config/nodes.yaml with the run's values), starts
the recorder, prediction, future-mask and planner nodes and then the bridge (which waits until
all of them are subscribed), waits until the bridge has driven its routes, then stops the others
with SIGINT (the recorder closes its file), escalating to SIGTERM / SIGKILL after a grace time. CPU
time and resident memory of every node are sampled from /proc while it runs.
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
from gp3_ros.core.errors import InputError
from gp3_ros.core.paths import config_dir
from gp3_ros.nodes import contract as C
from gp3_ros.nodes.settings import NodesConfig, load_nodes_config

NODE_MODULES = {"sim_bridge_node": "gp3_ros.nodes.sim_bridge",
                "trajectory_prediction_node": "gp3_ros.nodes.trajectory_prediction",
                "future_mask_node": "gp3_ros.nodes.future_mask",
                "planner_node": "gp3_ros.nodes.planner",
                "recorder_node": "gp3_ros.nodes.recorder"}
_PAGE = os.sysconf("SC_PAGE_SIZE")
_TICK = os.sysconf("SC_CLK_TCK")


def stack_env(base: dict | None = None) -> dict:
    """The environment of the nodes: the Fast DDS profile with a shared-memory segment large
    enough for the layer images (unless one is set), unbuffered logs."""
    env = dict(os.environ if base is None else base)
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(config_dir() / "fastdds_shm.xml"))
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

    def sample(self) -> None:
        """CPU seconds and resident MB from /proc (kept when the process is gone)."""
        try:
            stat = Path(f"/proc/{self.proc.pid}/stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            self.cpu_s = (int(fields[11]) + int(fields[12])) / _TICK
            rss = int(fields[21]) * _PAGE / 2 ** 20
            self.rss_mb_max = max(self.rss_mb_max, rss)
        except (OSError, ValueError, IndexError):
            pass

    def usage(self) -> dict:
        wall = (self.ended or time.monotonic()) - self.started
        return {"cpu_s": round(self.cpu_s, 3), "cpu_share": round(self.cpu_s / max(wall, 1e-9), 4),
                "rss_mb": round(self.rss_mb_max, 1), "exit_code": self.proc.returncode}


def start_node(name: str, params_file: Path, log_dir: Path, env: dict,
               extra_ros_args: list[str] | None = None) -> NodeProcess:
    log = log_dir / f"{name}.log"
    out = open(log, "w")
    cmd = [sys.executable, "-m", NODE_MODULES[name], "--ros-args", "--params-file",
           str(params_file)] + list(extra_ros_args or [])
    proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env,
                            start_new_session=True, preexec_fn=_default_sigint)
    out.close()
    return NodeProcess(name, proc, log)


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


def await_lists(nodes: list[str]) -> tuple[list[str], list[str]]:
    """The bridge's await_subscribers / await_publishers for the nodes of a run."""
    rec = 1 if "recorder_node" in nodes else 0
    has = {n: (1 if n in nodes else 0) for n in NODE_MODULES}
    pred, fut, plan = (has["trajectory_prediction_node"], has["future_mask_node"],
                       has["planner_node"])
    subs = {C.EGO_STATE.name: pred + fut + plan + rec, C.OBJECTS.name: pred + plan + rec,
            C.CONTEXT_PAST.name: plan + rec, C.PREDICTIONS.name: fut + rec,
            C.FUTURE.name: plan + rec}
    pubs = {C.COMMAND.name: plan, C.PREDICTIONS.name: pred, C.FUTURE.name: fut}
    return ([f"{k}={v}" for k, v in subs.items() if v], [f"{k}={v}" for k, v in pubs.items() if v])


def write_run_config(run_dir: Path, cfg: NodesConfig) -> Path:
    path = run_dir / "nodes.yaml"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False))
    os.replace(tmp, path)
    return path


def policy_inputs(policy: str, run_dir: Path) -> tuple[str, Path]:
    """(prediction mode, path of the observation.yaml the policy was trained with)."""
    from gp3_ros.policy import load_policy

    lp = load_policy(policy)
    path = run_dir / "observation.yaml"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(yaml.safe_dump(to_dict(lp.observation_config), sort_keys=False))
    os.replace(tmp, path)
    return lp.prediction, path


def prepare_run(run_dir: str | Path, *, policy: str = "gp3", town: str | None = None,
                net: str | None = None, density: str = "regular", seed: int = 0, routes: int = 0,
                max_steps: int = 0, mode: str = "lockstep", record: str | Path | None = None,
                nodes_config: str | Path | None = None, overrides: dict | None = None
                ) -> tuple[Path, list[str]]:
    """Write ``<run_dir>/nodes.yaml`` (one ROS parameter file for every node of the run) and
    return it with the node names to start (the bridge last). ``gp3 stack`` and
    launch/gp3_stack.launch.py both use it."""
    if routes <= 0 and max_steps <= 0:
        raise InputError("the stack needs routes >= 1 or max_steps >= 1 to know when to stop")
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    prediction, obs_yaml = policy_inputs(policy, run_dir)
    cfg = load_nodes_config(nodes_config)
    names = ["trajectory_prediction_node", "future_mask_node", "planner_node"]
    if record:
        names.insert(0, "recorder_node")
    subs, pubs = await_lists(names)
    bridge = dict(town=town or cfg.sim_bridge_node.ros__parameters.town, net=net or "",
                  density=density, seed=int(seed), routes=int(routes), max_steps=int(max_steps),
                  mode=mode, observation_config=str(obs_yaml),
                  routes_out=str(run_dir / "routes.json"), await_subscribers=subs,
                  await_publishers=pubs)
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
    return write_run_config(run_dir, cfg), names + ["sim_bridge_node"]


def run_stack(run_dir: str | Path, *, env: dict | None = None, timeout_s: float | None = None,
              on_route: Callable[[dict], None] | None = None,
              on_sample: Callable[[list[NodeProcess]], None] | None = None,
              sample_s: float = 0.5, linger_s: float = 1.0, **run) -> StackResult:
    """Drive ``routes`` routes (or ``max_steps`` steps) with the nodes as processes (``run``:
    the keyword arguments of :func:`prepare_run`). ``on_sample(nodes)`` is called every
    ``sample_s`` while the bridge runs; the other nodes are stopped ``linger_s`` after it ended
    (default 1 s: the messages of the bridge's last step still reach the recorder; with none, a
    realtime run's recording once missed its last ego state)."""
    run_dir = Path(run_dir)
    params, names = prepare_run(run_dir, **run)
    routes_out = run_dir / "routes.json"
    if routes_out.exists():
        routes_out.unlink()
    env = stack_env(env)
    nodes = [start_node(n, params, run_dir, env) for n in names]
    bridge_proc = nodes[-1]
    (run_dir / "pids.json").write_text(json.dumps({n.name: n.proc.pid for n in nodes}))
    interrupted = False
    seen = 0
    t0 = time.monotonic()
    try:
        while bridge_proc.proc.poll() is None:
            for n in nodes:
                n.sample()
            if on_route is not None:
                got = _read_routes(routes_out)
                for r in got.get("routes", [])[seen:]:
                    on_route(r)
                seen = len(got.get("routes", []))
            if on_sample is not None:
                on_sample(nodes)
            for n in nodes[:-1]:
                if n.proc.poll() == 2:  # a bad parameter or input: the run cannot work
                    raise InputError(f"{n.name}: {tail(n.log, 1).strip() or 'exit code 2'}")
            if timeout_s is not None and time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"the stack did not finish within {timeout_s} s")
            time.sleep(sample_s)
        bridge_proc.ended = time.monotonic()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        stop_nodes([bridge_proc])
        end = time.monotonic() + (0.0 if interrupted else linger_s)
        while time.monotonic() < end:
            for n in nodes[:-1]:
                n.sample()
            time.sleep(min(sample_s, max(0.0, end - time.monotonic())))
        stop_nodes(nodes[:-1])
    got = _read_routes(routes_out)
    if on_route is not None:
        for r in got.get("routes", [])[seen:]:
            on_route(r)
    return StackResult(got.get("routes", []), got.get("latency_ms", []), got.get("steps", 0),
                       {n.name: n.usage() for n in nodes}, run_dir, bridge_proc.proc.returncode,
                       interrupted)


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
