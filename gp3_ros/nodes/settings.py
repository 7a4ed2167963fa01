"""Parameters of every node (``config/nodes.yaml``), as typed, validated config dataclasses.

``config/nodes.yaml`` is laid out as a ROS 2 parameter file (``<node>: ros__parameters: ...``),
so the same file gives the documented defaults here and works as ``--ros-args --params-file``.
Each node declares one ROS parameter per field (with its description, type and default from the
file); the values it ends up with (file, ``-p key:=value`` overrides) are validated through these
dataclasses at start, and a bad one stops the node with a one-line message naming it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError
from gp3_ros.nodes.contract import BY_NAME


def respawn_param(default: bool):
    """``respawn``: read by the launcher (``gp3 stack``, launch/gp3_stack.launch.py), as
    launch_ros's ``Node(respawn=...)``; the node itself ignores it."""
    return param(default, "launcher: start the node again when it exits while the run goes on "
                 "(launch_ros respawn)")


def respawn_delay_param(default: float = 1.0):
    return param(default, "launcher: seconds between the exit and the new start (launch_ros "
                 "respawn_delay)", lo=0.0, hi=3600.0)


def nice_param(default: int = 0):
    return param(default, "launcher: the niceness the node runs at (0-19; higher yields the CPU "
                 "to the nodes on the command's critical path)", lo=0, hi=19)


def realtime_priority_param(default: int):
    """``realtime_priority``: applied by the node itself at start
    (:func:`gp3_ros.nodes.common.apply_realtime`), so under ``gp3 stack`` and ``ros2 launch``
    alike."""
    return param(default, "SCHED_FIFO priority of the node's threads (1-99; 0: the normal "
                 "scheduler, with nice): the command's critical path then never waits for a core "
                 "behind other work; where the system refuses it (no CAP_SYS_NICE / rtprio "
                 "limit) the node says so and runs normally", lo=0, hi=99)


def await_matched_param(default: list[str] | None = None):
    """``await_matched``: set by the launcher for the nodes it starts
    (:func:`gp3_ros.nodes.launcher.await_matched_lists`); by hand, it is empty but for the
    bridge's."""
    return param(list(default or []), "topic=count: before it takes any input, wait until "
                 "this node's publisher of each topic has matched that many subscriptions, so "
                 "that every node downstream, the recorder included, gets its first message "
                 "(a match is what DDS delivers to; a subscription in the graph may not be "
                 "matched yet)")


def await_timeout_param():
    return param(120.0, "stop waiting for the await_matched subscriptions after this long and "
                 "run on, saying which are missing (s)", lo=0.0, hi=86400.0)


def parse_await(entries: list[str], field: str) -> dict[str, int]:
    """``["topic=count", ...]`` -> ``{topic: count}``; a topic must be the contract's."""
    out = {}
    for e in entries:
        name, sep, count = str(e).partition("=")
        if not sep or not count.isdigit() or name not in BY_NAME:
            raise ConfigError(f"{field} entry {e!r} must be topic=count with a topic of the "
                              "contract (msg_docs/topics.md)")
        out[name] = int(count)
    return out


class AwaitsMatches:
    """The validation of ``await_matched`` (and ``await_publishers`` where there is one)."""

    def validate(self) -> None:
        parse_await(self.await_matched, "await_matched")
        if hasattr(self, "await_publishers"):
            parse_await(self.await_publishers, "await_publishers")


@dataclass
class BridgeConfig(AwaitsMatches):
    town: str = param("town01", "town to drive (see `gp3 towns`); ignored when net is set")
    net: str = param("", "a SUMO .net.xml to drive instead of a town")
    density: str = param("regular", "background traffic: empty, regular or dense",
                         choices=["empty", "regular", "dense"])
    seed: int = param(0, "first episode seed (episode k uses seed + k)", lo=0, hi=2 ** 31 - 1)
    routes: int = param(0, "stop after this many finished routes (0: never)", lo=0, hi=10 ** 6)
    max_steps: int = param(0, "stop after this many steps in all (0: never)", lo=0, hi=10 ** 9)
    mode: str = param("lockstep", "lockstep: the world advances when the command for the current "
                      "step has arrived (reproducible); realtime: rate_hz wall clock with the "
                      "latest command", choices=["lockstep", "realtime"])
    rate_hz: float = param(10.0, "step rate in realtime mode (Hz)", lo=0.1, hi=1000.0)
    command_timeout_s: float = param(60.0, "lockstep: give up (exit 1) when the command for a "
                                     "step has not come within this time (s)", lo=0.1, hi=86400.0)
    startup_timeout_s: float = param(120.0, "give up when the awaited matches and publishers "
                                     "have not come within this time (s)", lo=0.1, hi=86400.0)
    await_matched: list[str] = await_matched_param(
        ["/gp3/ego/state=3", "/gp3/perception/objects=2", "/gp3/bev/context_past=1"])
    await_publishers: list[str] = param(
        ["/gp3/control/command=1", "/gp3/prediction/trajectories=1", "/gp3/bev/future=1"],
        "topic=count: start the world only when, besides, each of these topics has that many "
        "publishers in the graph (the whole stack is up)")
    startup_settle_s: float = param(2.0, "wait this long after everything is up before the "
                                    "first step, so that the subscriptions' side of every match "
                                    "completes too (s)", lo=0.0, hi=60.0)
    world_config: str = param("", "world.yaml overrides (empty: the shipped config/world.yaml)")
    observation_config: str = param("", "observation.yaml the policy was trained with (empty: "
                                    "the shipped config/observation.yaml)")
    routes_out: str = param("", "write the finished routes and the step latencies to this JSON "
                            "file, rewritten atomically after every route (empty: none)")
    publish_viz: bool = param(True, "publish the object markers for viewers")
    clock_out: str = param("", "keep the current stamp and step count in this file, rewritten "
                           "in place every step, for the launcher's reports of node exits "
                           "(empty: none)")
    nice: int = nice_param(0)
    realtime_priority: int = realtime_priority_param(10)


@dataclass
class PredictionNodeConfig(AwaitsMatches):
    predictor: str = param("graph", "graph: the shipped learned models; cv: constant velocity; "
                           "none: predict nobody (O_f stays empty)",
                           choices=["graph", "cv", "none"])
    observation_config: str = param("", "observation.yaml (prediction range, history, cadence; "
                                    "empty: shipped)")
    torch_threads: int = param(1, "torch intra-op threads of the learned predictor", lo=1, hi=64)
    publish_viz: bool = param(True, "publish the predicted paths as markers")
    respawn: bool = respawn_param(True)
    respawn_delay: float = respawn_delay_param()
    await_matched: list[str] = await_matched_param()
    await_timeout_s: float = await_timeout_param()
    nice: int = nice_param(0)
    realtime_priority: int = realtime_priority_param(10)


@dataclass
class FutureMaskConfig(AwaitsMatches):
    observation_config: str = param("", "observation.yaml (crop, O_f, cadence; empty: shipped)")
    match: str = param("exact", "exact: O_f of step t waits for the prediction of its cadence "
                       "step (lockstep, bit for bit the offline O_f); latest: the newest "
                       "prediction at or before t (realtime)", choices=["exact", "latest"])
    publish_viz: bool = param(True, "publish the O_f maximum as an OccupancyGrid")
    respawn: bool = respawn_param(True)
    respawn_delay: float = respawn_delay_param()
    await_matched: list[str] = await_matched_param()
    await_timeout_s: float = await_timeout_param()
    nice: int = nice_param(0)
    realtime_priority: int = realtime_priority_param(10)


@dataclass
class PlannerConfig(AwaitsMatches):
    policy: str = param("gp3", "shipped policy name (gp3, gp3-no-prediction, gp3-cv, imitation) "
                        "or a policy checkpoint path")
    observation_config: str = param("", "observation.yaml the inputs are made with, checked "
                                    "against the policy's (empty: the policy's own)")
    input_timeout_s: float = param(1.0, "watchdog: an ego state or layers message older than "
                                   "this (or missing for a pending step) -> safe stop (s)",
                                   lo=0.01, hi=3600.0)
    prediction_wait_s: float = param(0.3, "wait this long for O_f of a step before the "
                                     "fallback (s); must be below input_timeout_s",
                                     lo=0.0, hi=3600.0)
    prediction_fallback: bool = param(True, "missing O_f -> constant-velocity O_f from the "
                                      "tracked objects (said on /diagnostics); false: safe stop")
    watchdog_hz: float = param(20.0, "watchdog check rate (Hz)", lo=0.1, hi=1000.0)
    torch_threads: int = param(1, "torch intra-op threads of the policy", lo=1, hi=64)
    publish_viz: bool = param(True, "publish the BEV colour composite")
    viz_every_steps: int = param(10, "publish the composite every this many steps (it costs "
                                 "about as much as the policy's forward pass)", lo=1,
                                 hi=10000)

    respawn: bool = respawn_param(False)
    respawn_delay: float = respawn_delay_param()
    await_matched: list[str] = await_matched_param()
    await_timeout_s: float = await_timeout_param()
    nice: int = nice_param(0)
    realtime_priority: int = realtime_priority_param(10)

    def validate(self) -> None:
        super().validate()
        if self.prediction_wait_s >= self.input_timeout_s:
            raise ConfigError(f"prediction_wait_s = {self.prediction_wait_s} must be below "
                              f"input_timeout_s = {self.input_timeout_s}")


@dataclass
class RecorderConfig(AwaitsMatches):
    output: str = param("gp3_stack.mcap", "a .mcap file, or a rosbag2 bag directory (any other "
                        "path; split by max_bag_size / max_bag_duration)")
    topics: list[str] = param(["*"], "regular expressions of the contract topics to record, "
                              "matched against the whole name ('*': every topic; ros2 bag -e)")
    exclude: str = param("", "a regular expression of topics not to record, matched against the "
                         "whole name (ros2 bag -x; empty: none)")
    compression: str = param("zstd", "chunk compression (zstd, lz4 or none)",
                             choices=["zstd", "lz4", "none"])
    max_bag_size: int = param(0, "split a bag directory into a new file at this size (bytes, "
                              "0: never)", lo=0)
    max_bag_duration: float = param(0.0, "split a bag directory into a new file when a file "
                                    "spans this long (s, 0: never)", lo=0.0)
    flush_interval_s: float = param(1.0, "end a chunk at least this often: a killed recorder "
                                    "leaves a file readable up to the last flush (s)",
                                    lo=0.01, hi=3600.0)
    chunk_size_kb: int = param(1024, "end a chunk when it reaches this size (KiB)", lo=1,
                               hi=1 << 20)
    respawn: bool = respawn_param(True)
    respawn_delay: float = respawn_delay_param()
    await_matched: list[str] = await_matched_param()
    await_timeout_s: float = await_timeout_param()
    nice: int = nice_param(10)
    realtime_priority: int = realtime_priority_param(1)


def _ros(cls, doc):
    """``{ros__parameters: cls}``: the ROS 2 parameter-file nesting of one node's section."""
    return dataclasses.make_dataclass(f"{cls.__name__}Section",
                                      [("ros__parameters", cls, section(cls, doc))])


BridgeSection = _ros(BridgeConfig, "sim_bridge_node parameters")
PredictionSection = _ros(PredictionNodeConfig, "trajectory_prediction_node parameters")
FutureMaskSection = _ros(FutureMaskConfig, "future_mask_node parameters")
PlannerSection = _ros(PlannerConfig, "planner_node parameters")
RecorderSection = _ros(RecorderConfig, "recorder_node parameters")


@dataclass
class NodesConfig:
    sim_bridge_node: BridgeSection = section(BridgeSection, "the simulator bridge")
    trajectory_prediction_node: PredictionSection = section(PredictionSection,
                                                            "tracked objects -> predictions")
    future_mask_node: FutureMaskSection = section(FutureMaskSection,
                                                  "predictions + ego -> O_f layers")
    planner_node: PlannerSection = section(PlannerSection, "layers + ego -> command")
    recorder_node: RecorderSection = section(RecorderSection, "topics -> MCAP")


def load_nodes_config(path: str | Path | None = None) -> NodesConfig:
    return load_config(NodesConfig, path, "nodes.yaml")


def node_defaults(node_name: str, path: str | Path | None = None):
    """The parameter dataclass of ``node_name`` with the defaults of ``config/nodes.yaml``."""
    cfg = load_nodes_config(path)
    if not hasattr(cfg, node_name):
        raise ConfigError(f"node {node_name!r} has no section in nodes.yaml")
    return getattr(cfg, node_name).ros__parameters
