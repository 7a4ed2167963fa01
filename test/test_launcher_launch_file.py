"""launch/gp3_stack.launch.py mirrors the launcher's supervision: each node gets respawn,
respawn_delay and its niceness from the run's parameter file (launch / launch_ros are not
installable here: minimal stand-ins record what the file asks of them)."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from ros_helpers import make_policy

ROOT = Path(__file__).resolve().parents[1]


def stand_ins(monkeypatch) -> list[dict]:
    made: list[dict] = []

    class Action:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Node(Action):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            made.append(kwargs)

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    mods = {"launch": {"LaunchDescription": Action},
            "launch.actions": {n: Action for n in ("DeclareLaunchArgument", "EmitEvent",
                                                   "OpaqueFunction", "RegisterEventHandler",
                                                   "SetEnvironmentVariable")},
            "launch.event_handlers": {"OnProcessExit": Action},
            "launch.events": {"Shutdown": Action},
            "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
            "launch_ros": {}, "launch_ros.actions": {"Node": Node}}
    for name, attrs in mods.items():
        m = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(m, k, v)
        monkeypatch.setitem(sys.modules, name, m)
    return made


@pytest.mark.slow  # loads torch and a policy (about 7 s)
def test_the_launch_file_gives_each_node_its_respawn_and_niceness(monkeypatch, tmp_path):
    made = stand_ins(monkeypatch)
    spec = importlib.util.spec_from_file_location("gp3_stack_launch",
                                                  ROOT / "launch" / "gp3_stack.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    policy = make_policy(tmp_path / "p.pt", "cv")
    context = {**mod.ARGUMENTS, "policy": str(policy), "record": str(tmp_path / "r.mcap"),
               "run_dir": str(tmp_path / "run")}
    mod._nodes(context)
    got = {m["name"]: (m["respawn"], m["respawn_delay"], m["prefix"]) for m in made}
    assert got == {"recorder_node": (True, 1.0, "nice -n 10"),
                   "trajectory_prediction_node": (True, 1.0, None),
                   "future_mask_node": (True, 1.0, None),
                   "planner_node": (False, 1.0, None),
                   "sim_bridge_node": (False, 0.0, None)}
    # the lag_steps argument reaches the run's observation config (empty: the policy's, 0)
    from gp3_ros.observation.builder import load_observation_config

    mod._nodes({**context, "run_dir": str(tmp_path / "lag1"), "lag_steps": "1"})
    assert load_observation_config(tmp_path / "lag1" / "observation.yaml").prediction.lag_steps == 1
    assert load_observation_config(tmp_path / "run" / "observation.yaml").prediction.lag_steps == 0
