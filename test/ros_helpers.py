"""Shared by the ROS tests: a small real policy checkpoint, an isolated DDS environment, bags.

The policy is an untrained GP3NetPolicy (small layers) whose head biases make it drive forward
and drift right, so a route ends by itself within a few seconds; it is written by the test into
its temp folder (no fake policy ships with the package).
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path

_DOMAINS = itertools.count((os.getpid() * 7) % 60 + 20)


def ros_env() -> dict:
    """The environment of one test's nodes: loopback discovery, a domain of its own."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(next(_DOMAINS) % 100 + 1)
    env.setdefault("GP3_CACHE", str(Path(__file__).resolve().parents[1] / ".cache" / "gp3_ros"))
    return env


def make_policy(path: Path, prediction: str = "graph", steer_alpha: float = 0.53) -> Path:
    import torch

    from gp3_ros.core.config import from_dict
    from gp3_ros.observation.builder import ObservationConfig, channel_table_of
    from gp3_ros.policy import PolicyConfig, save_policy
    from gp3_ros.policy.network import GP3NetPolicy

    torch.manual_seed(0)
    ocfg = ObservationConfig()
    cfg = from_dict(PolicyConfig, {"conv_channels": [4, 4, 8, 8, 8, 8],
                                   "measurement_hidden": [16, 16], "state_hidden": 32,
                                   "state_dim": 16, "policy_hidden": 16, "value_hidden": 16})
    model = GP3NetPolicy(cfg, len(channel_table_of(ocfg)), 192, 192)

    def inv(y: float) -> float:  # softplus^-1: alpha = softplus(bias) + 1
        return math.log(math.expm1(y))

    with torch.no_grad():
        model.alpha_head.weight.mul_(0.1)
        model.beta_head.weight.mul_(0.1)
        model.alpha_head.bias.copy_(torch.tensor([inv(2.0), inv(steer_alpha)]))
        model.beta_head.bias.copy_(torch.tensor([inv(0.5), inv(0.5)]))
    save_policy(path, model, prediction, ocfg, {"note": "untrained test policy"})
    return path


def read_bag(path: Path) -> dict[str, list]:
    """topic -> [(log time ns, decoded message)] read by rosbags (an independent reader)."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list] = {}
    with AnyReader([Path(path)]) as reader:
        for conn in reader.connections:
            out.setdefault(conn.topic, [])
        for conn, t, raw in reader.messages():
            out[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
