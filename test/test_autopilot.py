"""The SUMO autopilot: completes routes cleanly, its actions are recovered in our action space."""

import dataclasses
import math

import numpy as np
import pytest

from gp3_ros.agents.autopilot import AutopilotAgent, RandomAgent, hand_over, make_agent
from gp3_ros.core.errors import InputError
from gp3_ros.rules.config import load_rules_config
from gp3_ros.world.ego_dynamics import BicycleModel
from gp3_ros.world.sumo_session import EGO_ID
from gp3_ros.world.world import DrivingWorld


@pytest.fixture(scope="module")
def world():
    rules = load_rules_config()
    rules = dataclasses.replace(rules, route=dataclasses.replace(rules.route, min_length_m=150.0))
    w = DrivingWorld(town="town01", density="empty", seed=0, ego_driver="sumo",
                     rules_config=rules)
    yield w
    w.close()


def test_make_agent():
    assert make_agent("autopilot").ego_driver == "sumo"
    assert make_agent("random").ego_driver == "policy"
    with pytest.raises(InputError, match="world"):
        make_agent("follower")
    with pytest.raises(InputError, match="nope"):
        make_agent("nope")
    a = RandomAgent(seed=1).act()
    assert a.shape == (2,) and np.all(np.abs(a) <= 1)


def test_autopilot_completes_a_short_route_without_infraction(world):
    state = world.reset(seed=2)
    agent, info = AutopilotAgent(), {}
    kinds, actions, trace = [], [], []
    for _ in range(3000):
        r = world.step(agent.act(state, info))
        trace.append((state.ego.speed, state.ego.yaw, r.state.ego.speed, r.state.ego.yaw,
                      r.info["lane"]))
        state, info = r.state, r.info
        actions.append(info["action"])
        kinds += [i.kind for i in r.infractions]
        if world.routes_completed >= 1 or r.terminated or r.truncated:
            break
    assert world.routes_completed == 1 and kinds == []
    log = world.route_logs[0]
    assert log.ended_by == "arrived" and log.completion == 1.0
    rec = log.to_record("town01")
    assert rec.completed and rec.route_length_m >= 150.0
    actions = np.array(actions)
    assert np.all(np.abs(actions) <= 1.0)
    assert actions[:, 0].max() > 0.1  # it accelerated ...
    # ... and the recovered action, fed to our bicycle model, reproduces SUMO's motion.
    m = BicycleModel(world.cfg.ego, world.cfg.step_length)
    errs_v, errs_yaw = [], []
    for (v0, yaw0, v1, yaw1, _), a in zip(trace, actions):
        m.reset(0.0, 0.0, yaw0, v0)
        m.step(a)
        if abs(a[0]) < 1 and abs(a[1]) < 1:  # not clipped
            errs_v.append(abs(m.v - v1))
            errs_yaw.append(abs(math.atan2(math.sin(m.yaw - yaw1), math.cos(m.yaw - yaw1))))
    assert len(errs_v) > 0.8 * len(trace)
    assert max(errs_v) < 1e-6 and max(errs_yaw) < 1e-6


@pytest.mark.slow
def test_recovered_steer_sign_in_turns(world):
    """Right turns give steer > 0 (paper convention), left turns steer < 0."""
    seen = {"r": [], "l": []}
    for seed in range(10):
        world.reset(seed=seed)
        for _ in range(1500):
            r = world.step(np.zeros(2))
            lane = r.info["lane"]
            d = world.index.via_dir.get(lane)
            if d in seen and r.state.ego.speed > 1.0:
                seen[d].append(r.info["action"][1])
            if r.terminated or r.truncated or world.routes_completed:
                break
        if len(seen["r"]) > 5 and len(seen["l"]) > 5:
            break
    assert len(seen["r"]) > 5 and len(seen["l"]) > 5
    assert np.mean(seen["r"]) > 0.05 and np.mean(seen["l"]) < -0.05


def test_hand_over_to_policy_and_back(world):
    world.reset(seed=4)
    for _ in range(80):
        world.step(np.zeros(2))
    v = world.state.ego.speed
    assert v > 2.0
    hand_over(world, "policy")
    ts = world.session.ts
    assert ts.vehicle.getSpeedMode(EGO_ID) == 0
    for _ in range(5):
        r = world.step(np.array([-1.0, 0.0]))  # our model brakes now
    assert r.state.ego.speed < v - 2.0
    assert ts.vehicle.getPosition(EGO_ID) == pytest.approx(world.model.front_bumper, abs=1e-6)
    hand_over(world, "sumo")
    assert ts.vehicle.getSpeedMode(EGO_ID) == 31
    for _ in range(30):
        r = world.step(np.zeros(2))
    assert not r.terminated
    world.reset(seed=5)
    assert world.ego_driver == "sumo"  # the hand-over ends with the episode
