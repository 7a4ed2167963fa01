"""A scripted ego driven INTO each infraction through DrivingWorld, and compliant drives with none.

Scenario set-up uses the world's documented test hooks: ``world.session.ts`` (libsumo) to place
other agents and force signals, ``world.place_ego`` to put the ego somewhere. The ego is driven by
``RouteFollowerAgent`` (pure pursuit on the route through our bicycle model) at a fixed speed, so
it ignores whatever it should stop for.
"""

import dataclasses

import numpy as np
import pytest

from gp3_ros.agents.autopilot import AutopilotAgent, RouteFollowerAgent
from gp3_ros.rules.config import load_rules_config
from gp3_ros.world.sumo_session import EGO_ID
from gp3_ros.world.world import DrivingWorld


@pytest.fixture(scope="module")
def world():
    w = DrivingWorld(town="town01", density="empty", seed=0)
    yield w
    w.close()


def find_seed(w, pred, n=80):
    for seed in range(n):
        w.reset(seed=seed)
        if pred(w):
            return seed
    pytest.fail("no suitable route found for the scenario")


def first_lane_len(w):
    return w.index.lanes[str(w.route.lane_ids[0])].length


def run(w, act, steps, setup_each=None):
    """Step until termination; returns all infraction kinds seen."""
    kinds = []
    state, info = w.state, {}
    for k in range(steps):
        if setup_each:
            setup_each(k)
        r = w.step(act(state, info))
        state, info = r.state, r.info
        kinds += [i.kind for i in r.infractions]
        if r.terminated or r.truncated:
            break
    return kinds


def test_collision_with_a_vehicle(world):
    w = world
    find_seed(w, lambda w: first_lane_len(w) > 60)
    ts = w.session.ts
    lane = str(w.route.lane_ids[0])
    pos = ts.vehicle.getLanePosition(EGO_ID) + 30.0
    ts.route.add("obstacle_route", [w.route.edges[0]])
    ts.vehicle.add("obstacle", "obstacle_route", departLane=str(w.index.lanes[lane].index),
                   departPos=f"{pos:.2f}", departSpeed="0")
    ts.vehicle.setSpeed("obstacle", 0.0)
    kinds = run(w, RouteFollowerAgent(w, speed=8.0).act, 200)
    assert kinds[:1] == ["collision_vehicle"]


def test_collision_with_a_pedestrian(world):
    w = world
    find_seed(w, lambda w: first_lane_len(w) > 50)
    ts = w.session.ts
    edge = w.route.edges[0]
    ts.person.add("walker", edge, 0.0)
    ts.person.appendWalkingStage("walker", [edge], 10.0)
    p = w.route.point_at(w.projection.s + 20.0)
    yaw_deg = 0.0

    def hold_on_lane(k):  # keep the person standing in the ego's lane
        if "walker" in ts.person.getIDList():
            ts.person.moveToXY("walker", edge, float(p[0]), float(p[1]), yaw_deg, keepRoute=2)

    kinds = run(w, RouteFollowerAgent(w, speed=6.0).act, 200, hold_on_lane)
    assert kinds[:1] == ["collision_pedestrian"]


def test_collision_with_the_layout(world):
    w = world
    find_seed(w, lambda w: first_lane_len(w) > 50)
    follow = RouteFollowerAgent(w, speed=7.0)

    def act(state, info):
        if state.time - w.route_log.start_time < 2.0:
            return follow.act(state, info)
        return np.array([0.2, 1.0])  # hard right: over the kerb onto the sidewalk

    kinds = run(w, act, 200)
    assert "collision_layout" in kinds


def test_red_light_running(world):
    w = world
    find_seed(w, lambda w: len(w.route.light_s) and 20 < w.route.light_s[0] < 150)
    ts = w.session.ts
    tls = str(w.index.light_tls[w.route.light_line[0]])
    n = len(ts.trafficlight.getRedYellowGreenState(tls))
    ts.trafficlight.setRedYellowGreenState(tls, "r" * n)
    kinds = run(w, RouteFollowerAgent(w, speed=7.0).act, 400)
    assert kinds[:1] == ["red_light"]


def test_stop_sign_running():
    w = DrivingWorld(town="town03", density="empty", seed=0)
    try:
        find_seed(w, lambda w: len(w.route.stop_s) and 15 < w.route.stop_s[0] < 200)
        kinds = run(w, RouteFollowerAgent(w, speed=6.0).act, 600)
        assert kinds[:1] == ["stop_sign"]
    finally:
        w.close()


def _turn_with_straight_option(w):
    """Arc length of the route's first turn at a junction that also lets traffic go straight."""
    idx = w.index
    for via in w.route.lanes:
        if via not in idx.via_from:
            continue
        d = idx.via_dir.get(via, "s")
        src = idx.via_from[via]
        straight = any(f == src and idx.via_dir.get(v) == "s" for v, f in idx.via_from.items())
        if d in ("l", "r") and straight:
            where = np.flatnonzero(w.route.lane_ids == via)
            if len(where):
                return float(w.route.s[where[0]])
        return None
    return None


def test_route_deviation(world):
    w = world
    find_seed(w, lambda w: (_turn_with_straight_option(w) or 0) > 25)
    s_turn = _turn_with_straight_option(w)
    follow = RouteFollowerAgent(w, speed=6.0)

    def act(state, info):
        if info.get("route_s", 0.0) < s_turn - 6.0:
            return follow.act(state, info)
        return np.array([0.0, 0.0])  # go straight where the route turns

    kinds = run(w, act, 300)
    assert kinds[:1] == ["route_deviation"]


def _reverse_lane(w):
    """The vehicle lane of the opposite carriageway of the route's first edge, if any."""
    e = w.index.net.getEdge(w.route.edges[0])
    for o in e.getToNode().getOutgoing():
        if o.getToNode() is e.getFromNode():
            lanes = [ln for ln in o.getLanes() if ln.allows("passenger")]
            if lanes:
                return lanes[-1]  # its leftmost lane: next to ours
    return None


def test_wrong_way(world):
    w = world
    find_seed(w, lambda w: first_lane_len(w) > 60 and _reverse_lane(w) is not None)
    lane = _reverse_lane(w)
    shape = np.asarray(lane.getShape())
    ego = w.state.ego
    # Closest point of the opposite lane, the ego keeps OUR heading: against that lane's traffic.
    d = np.hypot(*(shape - ego.xy).T)
    a, b = shape[max(0, int(np.argmin(d)) - 1)], shape[min(len(shape) - 1, int(np.argmin(d)) + 1)]
    t = np.clip(np.dot(ego.xy - a, b - a) / max(np.dot(b - a, b - a), 1e-9), 0, 1)
    p = a + t * (b - a)
    w.place_ego(float(p[0]), float(p[1]), ego.yaw, 5.0)
    kinds = run(w, lambda s, i: np.array([0.0, 0.0]), 100)
    assert kinds[:1] == ["wrong_way"]


def test_blocked():
    rules = load_rules_config()
    rules = dataclasses.replace(rules, infractions=dataclasses.replace(
        rules.infractions, blocked_time_s=3.0))
    w = DrivingWorld(town="town01", density="empty", seed=0, rules_config=rules)
    try:
        find_seed(w, lambda w: (len(w.route.light_s) == 0 or w.route.light_s[0] > 50)
                  and (len(w.route.stop_s) == 0 or w.route.stop_s[0] > 50))
        kinds = run(w, lambda s, i: np.array([-1.0, 0.0]), 100)
        assert kinds[:1] == ["blocked"]
    finally:
        w.close()


@pytest.mark.slow
def test_compliant_drives_report_no_infraction():
    """The autopilot (SUMO drives) in town01 and the v_assigned-obeying route follower in
    town03 (all-way stops) finish routes without any infraction."""
    w = DrivingWorld(town="town01", density="empty", seed=0, ego_driver="sumo")
    try:
        w.reset(seed=1)
        kinds = run_until_routes(w, AutopilotAgent(), 2, 4000)
        assert kinds == [] and w.routes_completed >= 2
    finally:
        w.close()
    w = DrivingWorld(town="town03", density="empty", seed=0)
    try:
        w.reset(seed=1)
        kinds = run_until_routes(w, RouteFollowerAgent(w), 2, 4000)
        assert kinds == [] and w.routes_completed >= 2
        assert sum(r.counters.get("stop_signs_met", 0) + r.counters.get("lights_met", 0)
                   for r in w.route_logs) > 0  # it did meet controlled junctions
    finally:
        w.close()


def run_until_routes(w, agent, n_routes, max_steps):
    kinds = []
    state, info = w.state, {}
    for _ in range(max_steps):
        r = w.step(agent.act(state, info))
        state, info = r.state, r.info
        kinds += [i.kind for i in r.infractions]
        if r.terminated or r.truncated or w.routes_completed >= n_routes:
            break
    return kinds
