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
