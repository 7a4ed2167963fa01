"""The paper's reward terms against hand values, and v_assigned near each kind of hazard."""

import dataclasses

import numpy as np
import pytest

from gp3_ros.core.errors import ConfigError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW, AgentArray, EgoState
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.assigned_speed import (assigned_speed, assigned_speed_detail,
                                          obeyed_stop_lines)
from gp3_ros.rules.infractions import Infraction
from gp3_ros.rules.reward import compute_reward
from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import RouteProjection, plan_route
from netgen import netgenerate

CFG = load_rules_config()


def ego(v=5.0, yaw=0.0, x=0.0, y=0.0):
    return EgoState(x, y, yaw, v, v, 0.0, 0.0, 0.0, 0.0)


def proj(lateral=0.0, heading=0.0, distance=None):
    return RouteProjection(0.0, lateral, heading, 0, abs(lateral) if distance is None else distance)


def test_reward_terms_hand_values():
    r, t = compute_reward(CFG, ego(v=4.0, yaw=0.2), proj(lateral=-1.0, heading=0.0), 6.0, 12.0,
                          0.30, 0.25, [])
    assert t["r_route"] == 0.0 and t["r_halt"] == 0.0 and t["r_term"] == 0.0
    assert t["r_vel"] == pytest.approx(1 - 2.0 / 12.0)
    assert t["r_pos"] == pytest.approx(-0.5)
    assert t["r_hd"] == pytest.approx(-0.2)
    assert t["r_act"] == pytest.approx(-0.1)
    assert r == pytest.approx(1 - 2 / 12 - 0.5 - 0.2 - 0.1)
    assert set(t) == {"r_route", "r_halt", "r_vel", "r_pos", "r_hd", "r_act", "r_term"}


def test_reward_deviation_halt_action_threshold_and_heading_wrap():
    # Deviation at exactly 3.5 m; halted at 0.1 m/s with v_assigned > 0.5; steer change 0.01.
    r, t = compute_reward(CFG, ego(v=0.1, yaw=np.pi - 0.1), proj(3.5, heading=-np.pi + 0.1),
                          3.0, 10.0, 0.11, 0.10, [])
    assert t["r_route"] == -1.0 and t["r_halt"] == -1.0
    assert t["r_act"] == 0.0  # |0.11 - 0.10| is not > 0.01
    assert t["r_hd"] == pytest.approx(-0.2)  # wrapped: 0.2 rad, not 2 pi - 0.2
    assert t["r_vel"] == pytest.approx(1 - 2.9 / 10.0)
    assert t["r_pos"] == pytest.approx(-1.75)
    assert r == pytest.approx(sum(t.values()))
    # Waiting legitimately (v_assigned 0): no halt penalty by default, -1 with the paper's rule.
    _, t = compute_reward(CFG, ego(v=0.0), proj(), 0.0, 10.0, 0.0, 0.0, [])
    assert t["r_halt"] == 0.0 and t["r_vel"] == 1.0
    paper = dataclasses.replace(CFG, reward=dataclasses.replace(CFG.reward,
                                                                halt_requires_assigned=False))
    _, t = compute_reward(paper, ego(v=0.0), proj(), 0.0, 10.0, 0.0, 0.0, [])
    assert t["r_halt"] == -1.0


def test_terminal_penalty_only_for_unpenalised_terminations():
    inf = lambda k: Infraction(k, 0.0, 0.0, 0.0)
    _, t = compute_reward(CFG, ego(), proj(), 5.0, 10.0, 0.0, 0.0, [inf("collision_vehicle")])
    assert t["r_term"] == -1.0
    _, t = compute_reward(CFG, ego(), proj(), 5.0, 10.0, 0.0, 0.0, [inf("route_deviation")])
    assert t["r_term"] == 0.0
    off = dataclasses.replace(CFG, reward=dataclasses.replace(CFG.reward, terminal_penalty=0.0))
    _, t = compute_reward(off, ego(), proj(), 5.0, 10.0, 0.0, 0.0, [inf("red_light")])
    assert t["r_term"] == 0.0


def test_config_validation(tmp_path):
    bad = tmp_path / "rules.yaml"
    bad.write_text("assigned_speed:\n  vehicle_slow_m: 2.0\n  vehicle_stop_m: 4.0\n")
    with pytest.raises(ConfigError, match="vehicle_slow_m"):
        load_rules_config(bad)
    bad.write_text("reward:\n  route_penalty: 3.0\n")
    with pytest.raises(ConfigError, match="route_penalty = 3.0 is out of range"):
        load_rules_config(bad)
    bad.write_text("infractions:\n  nope: 1\n")
    with pytest.raises(ConfigError, match="nope is not a known parameter"):
        load_rules_config(bad)


# ------------------------------------------------------------------------------ v_assigned

@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    d = tmp_path_factory.mktemp("nets")
    grid = RoadIndex.from_net(netgenerate(
        d / "grid.net.xml", "--grid", "--grid.number", "3", "--grid.length", "100",
        "--tls.guess", "true", "--tls.guess.threshold", "40", "--sidewalks.guess",
        "--crossings.guess", "--walkingareas"))
    allway = RoadIndex.from_net(netgenerate(
        d / "allway.net.xml", "--grid", "--grid.number", "3", "--grid.length", "100",
        "--default-junction-type", "allway_stop"))
    return grid, allway


def _route(index, attr):
    for seed in range(50):
        r = plan_route(index, np.random.default_rng(seed), 200.0)
        if getattr(r, attr) and getattr(r, attr)[0].s > 60:
            return r
    raise AssertionError(attr)


def _at(route, s, v=8.0):
    p = route.point_at(s)
    e = ego(v=v, yaw=route.heading_at(s), x=p[0], y=p[1])
    return e, route.project(p)


def _car(route, s, lateral=0.0, length=4.5, width=1.9):
    h = route.heading_at(s)
    p = route.point_at(s) + lateral * np.array([-np.sin(h), np.cos(h)])
    return AgentArray(np.array([1]), p[None], np.array([h]), np.zeros(1), np.array([length]),
                      np.array([width]))


def test_free_road_gives_the_capped_limit(nets):
    grid, _ = nets
    r = _route(grid, "light_events")
    e, p = _at(r, 20.0)
    greens = np.full(len(grid.light_lines), LIGHT_GREEN, np.int8)
    v, cause, _ = assigned_speed_detail(grid, r, p, e, AgentArray.empty(), AgentArray.empty(),
                                        greens, CFG)
    assert v == pytest.approx(min(r.speed_limit[p.index + 1], CFG.assigned_speed.v_max_mps))
    assert cause == "limit"


def test_leading_vehicle_ramp(nets):
    grid, _ = nets
    r = _route(grid, "light_events")
    c = CFG.assigned_speed
    e, p = _at(r, 20.0)
    greens = np.full(len(grid.light_lines), LIGHT_GREEN, np.int8)
    v_lim = min(r.speed_limit[p.index + 1], c.v_max_mps)
    for gap in (2.0, 4.0, 8.0, 12.0, 19.0, 30.0):
        car = _car(r, 20.0 + 2.25 + gap + 2.25)
        v = assigned_speed(grid, r, p, e, car, AgentArray.empty(), greens, CFG)
        want = v_lim * np.clip((gap - c.vehicle_stop_m) / (c.vehicle_slow_m - c.vehicle_stop_m),
                               0, 1)
        assert v == pytest.approx(want, abs=1e-6), gap
    # A car in the next lane (3.2 m aside) or behind the ego does not slow it down.
    for car in (_car(r, 30.0, lateral=3.2), _car(r, 12.0)):
        assert assigned_speed(grid, r, p, e, car, AgentArray.empty(), greens, CFG) == \
            pytest.approx(v_lim)


def test_pedestrian_in_corridor(nets):
    grid, _ = nets
    r = _route(grid, "light_events")
    c = CFG.assigned_speed
    e, p = _at(r, 20.0)
    greens = np.full(len(grid.light_lines), LIGHT_GREEN, np.int8)
    ped = _car(r, 20.0 + 2.25 + 10.0, lateral=2.0, length=0.0, width=0.0)
    v, cause, d = assigned_speed_detail(grid, r, p, e, AgentArray.empty(), ped, greens, CFG)
    v_lim = min(r.speed_limit[p.index + 1], c.v_max_mps)
    assert cause == "pedestrian" and d == pytest.approx(10.0, abs=1e-6)
    assert v == pytest.approx(v_lim * (10.0 - c.pedestrian_stop_m) /
                              (c.pedestrian_slow_m - c.pedestrian_stop_m))


@pytest.mark.parametrize("colour", [LIGHT_RED, LIGHT_YELLOW, LIGHT_GREEN])
def test_light_ahead(nets, colour):
    grid, _ = nets
    r = _route(grid, "light_events")
    c = CFG.assigned_speed
    ev = r.light_events[0]
    states = np.full(len(grid.light_lines), LIGHT_GREEN, np.int8)
    states[ev.line] = colour
    d_line = 10.0
    e, p = _at(r, ev.s - 2.25 - d_line)
    v, cause, d = assigned_speed_detail(grid, r, p, e, AgentArray.empty(), AgentArray.empty(),
                                        states, CFG)
    if colour == LIGHT_GREEN:
        assert cause != "light"
    else:
        v_lim = min(r.speed_limit[p.index + 1], c.v_max_mps)
        assert cause == "light" and d == pytest.approx(d_line, abs=1e-6)
        assert v == pytest.approx(v_lim * (d_line - c.light_stop_m) /
                                  (c.light_slow_m - c.light_stop_m), abs=1e-6)
    # Once the front is past the line the light no longer matters.
    e, p = _at(r, ev.s - 2.25 + 0.5)
    _, cause, _ = assigned_speed_detail(grid, r, p, e, AgentArray.empty(), AgentArray.empty(),
                                        states, CFG)
    assert cause != "light"


def test_stop_sign_until_stopped(nets):
    _, allway = nets
    r = _route(allway, "stop_events")
    ev = r.stop_events[0]
    e, p = _at(r, ev.s - 2.25 - 5.0)
    v, cause, d = assigned_speed_detail(allway, r, p, e, AgentArray.empty(), AgentArray.empty(),
                                        np.zeros(0, np.int8), CFG)
    assert cause == "stop_sign" and d == pytest.approx(5.0, abs=1e-6) and v > 0
    e, p = _at(r, ev.s - 2.25 - 0.5)
    assert assigned_speed(allway, r, p, e, AgentArray.empty(), AgentArray.empty(),
                          np.zeros(0, np.int8), CFG) == 0.0
    # After a stop 0.5 m before the line the sign is obeyed: back to the limit / turn speed.
    v, cause, _ = assigned_speed_detail(allway, r, p, e, AgentArray.empty(), AgentArray.empty(),
                                        np.zeros(0, np.int8), CFG, distance_since_stop=0.0)
    assert cause != "stop_sign" and v > 0


def test_a_stop_sign_is_obeyed_after_the_stop_and_stays_obeyed_past_the_line(nets):
    """The lines the world marks as done (and the BEV stops drawing) follow the rule that
    releases v_assigned: none before the stop, this line after it, still after the front passed
    the line (the distance since the stop grows as the line falls behind)."""
    _, allway = nets
    r = _route(allway, "stop_events")
    ev = r.stop_events[0]
    e, p = _at(r, ev.s - 2.25 - 0.5)
    assert obeyed_stop_lines(r, p, e, float("inf"), CFG).size == 0
    assert obeyed_stop_lines(r, p, e, 9.0, CFG).size == 0  # stopped 9.5 m before: too far
    assert ev.line in obeyed_stop_lines(r, p, e, 0.0, CFG).tolist()
    e, p = _at(r, ev.s - 2.25 + 6.0)  # 6 m on, front past the line, no stop since
    assert ev.line in obeyed_stop_lines(r, p, e, 6.5, CFG).tolist()


def test_shipped_rules_yaml_matches_the_documented_defaults():
    import yaml

    from gp3_ros.core.config import flatten
    from gp3_ros.core.paths import config_dir
    from gp3_ros.rules.config import RulesConfig

    assert load_rules_config() == RulesConfig()
    text = (config_dir() / "rules.yaml").read_text()
    data = yaml.safe_load(text)
    lines = text.splitlines()
    for key, (_, doc) in flatten(RulesConfig()).items():
        section, name = key.split(".")
        assert name in data[section], key
        assert doc
        i = next(k for k, ln in enumerate(lines) if ln.strip().startswith(f"{name}:"))
        assert lines[i - 1].strip().startswith("#"), f"{key} has no comment line"
