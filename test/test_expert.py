"""The privileged expert (the ``follower``: pure pursuit on the route at the world's v_assigned):
its label is a function of the current state only (DAgger asks it at states the student drives
into), it corrects the student, and it drives routes through traffic."""

import math

import numpy as np
import pytest

from gp3_ros.agents.autopilot import RouteFollowerAgent
from gp3_ros.world.world import DrivingWorld


@pytest.fixture(scope="module")
def world():
    w = DrivingWorld(town="town01", density="regular", seed=3, ego_driver="policy")
    yield w
    w.close()


def test_the_label_depends_on_the_state_only(world):
    """A student drives (the expert's action with a seeded steering and throttle error, as in
    a DAgger round where the expert's actions are not executed); at every state the driving
    expert, a fresh expert and a second query give the same label."""
    rng = np.random.default_rng(0)
    state = world.reset(seed=5)
    expert = RouteFollowerAgent(world)
    expert.reset(state)
    r = world.step(np.zeros(2))
    state, info = r.state, r.info
    for step in range(150):
        label = expert.act(state, info)
        fresh = RouteFollowerAgent(world)
        fresh.reset(state)
        assert np.array_equal(label, fresh.act(state, info)), step
        assert np.array_equal(label, expert.act(state, info)), step
        assert label.shape == (2,) and np.all(np.abs(label) <= 1.0)
        student = np.clip(label + rng.normal(0.0, [0.3, 0.2]), -1.0, 1.0)
        r = world.step(student)
        state, info = r.state, r.info
        if r.terminated or r.truncated:
            break
    assert step > 50


def test_the_label_steers_back_to_the_route_and_tracks_v_assigned(world):
    state = world.reset(seed=6)
    expert = RouteFollowerAgent(world)
    route = world.route
    steers = {}
    for side in (+1.0, -1.0):  # + = the student left the ego 1.2 m left of the route
        proj = world.projection
        s = proj.s + 5.0
        h = route.heading_at(s)
        p = route.point_at(s) + side * 1.2 * np.array([-math.sin(h), math.cos(h)])
        world.place_ego(p[0], p[1], h, speed=5.0)
        r = world.step(np.zeros(2))
        steers[side] = expert.act(r.state, r.info)[1]
    assert steers[+1.0] > 0.05 and steers[-1.0] < -0.05  # steer +1 = full right
    r = world.step(np.zeros(2))
    ego = r.state.ego
    faster = dict(r.info, v_assigned=ego.speed + 3.0)
    stop = dict(r.info, v_assigned=0.0)
    assert expert.act(r.state, faster)[0] > 0.0
    assert expert.act(r.state, stop)[0] < 0.0


def test_a_stop_demand_is_a_full_brake_held_at_standstill(world):
    """v_assigned 0 (a red light, a stop sign, a queue) gives brake 1 at any speed, standing
    still included, where the P-controller alone fades to a coast (the student crept); a small
    positive v_assigned is still tracked proportionally."""
    state = world.reset(seed=6)
    expert = RouteFollowerAgent(world)
    proj = world.projection
    h = world.route.heading_at(proj.s + 5.0)
    p = world.route.point_at(proj.s + 5.0)
    for speed in (0.0, 0.3, 6.0):
        world.place_ego(p[0], p[1], h, speed=speed)
        r = world.step(np.zeros(2))
        assert expert.act(r.state, dict(r.info, v_assigned=0.0))[0] == -1.0, speed
    slow = dict(r.info, v_assigned=r.state.ego.speed - 0.4)
    assert expert.act(r.state, slow)[0] == pytest.approx(-0.4 * expert.gain, abs=1e-9)


@pytest.mark.slow
def test_the_expert_completes_routes_in_regular_traffic(world):
    state = world.reset(seed=1)
    expert = RouteFollowerAgent(world)
    expert.reset(state)
    info: dict = {}
    for _ in range(6000):
        r = world.step(expert.act(state, info))
        state, info = r.state, r.info
        if world.routes_completed >= 2 or r.terminated or r.truncated:
            break
    logs = world.route_logs
    assert [log.ended_by for log in logs[:2]] == ["arrived", "arrived"]
    assert all(not log.infractions for log in logs[:2])
