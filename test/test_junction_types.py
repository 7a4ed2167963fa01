"""Every junction type of SUMO's network format (issue 22): each loads, is listed with how the
rules drive it, is driven by SUMO's autopilot without infraction, and the BEV draws its lights
and signs as the channel table says (green 80, yellow 170, red 255, stop sign 210). A closed
rail crossing is a red light; a turn on red is a stop line. Networks: test/junction_nets.py."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, AgentArray, EgoState
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.assigned_speed import assigned_speed
from gp3_ros.rules.infractions import InfractionMonitor, StepInput
from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import build_route
from gp3_ros.world import towns as T
from junction_nets import NODE_TYPES, junction_net

REPO = Path(__file__).resolve().parents[1]
CFG = load_rules_config()
GREEN, YELLOW, RED, STOP = 80, 170, 255, 210
#: lights-channel values the BEV may show near each junction type (and must show at least one of)
BEV_VALUES = {"traffic_light": {GREEN, YELLOW, RED},
              "traffic_light_unregulated": {GREEN, YELLOW, RED},
              "traffic_light_right_on_red": {GREEN, YELLOW, RED, STOP},
              "rail_crossing": {GREEN},  # no trains: open
              "allway_stop": {STOP}, "priority_stop": {STOP}}


@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    d = tmp_path_factory.mktemp("junction_nets")
    return {kind: junction_net(d, kind) for kind in NODE_TYPES}


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_rail_crossings_and_rail_signals_load(nets, cache):
    # Their programs are built by SUMO at load time: no <tlLogic> in the file, rail links with
    # linkIndex -1 (issue 22: refused with "traffic light ... has no program" before).
    for kind in ("rail_crossing", "rail_signal"):
        town = T.town_from_net(nets[kind])
        assert town.junction_types[kind] == 1
    assert len(RoadIndex.from_net(nets["rail_crossing"]).light_lines) == 2  # the road's links


@pytest.mark.slow
def test_every_junction_type_loads_and_is_said_how_it_is_driven(nets, cache):
    for kind, path in nets.items():
        town = T.town_from_net(path)  # rail_crossing / rail_signal: no <tlLogic>, linkIndex -1
        assert town.junction_types.get(kind, 0) >= 1, (kind, town.junction_types)
        rows = T.junction_handling(town.junction_types)
        assert all(r["handled"] and r["how"] for r in rows), rows
    assert T.junction_handling({"internal": 2})[0]["how"].startswith("a waiting point")
    env = dict(os.environ)
    res = subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "towns", "--net",
                          str(nets["rail_crossing"]), "--json"], capture_output=True, text=True,
                         env=env, cwd=REPO, timeout=120)
    assert res.returncode == 0, res.stderr
    listed = {r["type"]: r for r in json.loads(res.stdout)["towns"][0]["junction_types"]}
    assert set(listed) == {"rail_crossing", "dead_end"}
    assert listed["rail_crossing"]["handled"] and "train" in listed["rail_crossing"]["how"]


def test_the_check_refuses_what_sumo_refuses_and_says_so(nets, tmp_path, cache):
    text = nets["traffic_light"].read_text()
    cases = {
        # a signal without its program: SUMO says "The tls 'C' is not known"
        "traffic light 'C' has no program": re.sub(r"<tlLogic.*?</tlLogic>", "", text, flags=re.S),
        # a controlled link without an index: SUMO says "Invalid linkIndex '-1'"
        "linkIndex '-1' outside": text.replace('linkIndex="0"', 'linkIndex="-1"', 1),
        # a junction type SUMO does not know
        "type 'bogus', not a SUMO junction type": nets["priority"].read_text().replace(
            'id="C" type="priority"', 'id="C" type="bogus"'),
    }
    for k, (what, body) in enumerate(cases.items()):
        p = tmp_path / f"refused{k}.net.xml"
        p.write_text(body)
        with pytest.raises(InputError, match=re.escape(what)) as e:
            T.town_from_net(p)
        assert "SUMO refuses it" in str(e.value) and "\n" not in str(e.value)
    # The rail crossing's own road links do carry an index, its rail links -1: accepted.
    rc = nets["rail_crossing"].read_text()
    assert 'linkIndex="-1"' in rc and "<tlLogic" not in rc


def _ego_at(p, yaw, v):
    return EgoState(float(p[0]), float(p[1]), yaw, v, v, 0.0, 0.0, 0.0, 0.0, 4.5, 1.8)


def test_a_turn_on_red_is_a_stop_line(nets):
    index = RoadIndex.from_net(nets["traffic_light_right_on_red"])
    route = build_route(index, ["WC", "CS"])  # west to south: a right turn
    ev = route.light_events[0]
    tls, link = index.via_tls[ev.via]
    n = len(index.light_lines)
    states = {tls: "".join("s" if k == link else "r" for k in range(n))}
    turns = index.light_stops(states)
    assert turns[ev.line] and turns.sum() == 1

    def drive(stop_at=None, tls_states=states):
        mon = InfractionMonitor(index, CFG)
        mon.reset(route)
        found, t, hint = [], 0.0, None
        for s in np.arange(ev.s - 25.0, ev.s + 4.0, 0.5):
            v = 0.0 if stop_at is not None and abs(s - stop_at) < 0.3 else 5.0
            p = route.point_at(s)
            proj = route.project(p, hint)
            hint = proj.index
            ego = _ego_at(p, route.heading_at(s), v)
            lane = route.lane_ids[route.index_at(s + 2.25) + 1]
            found += mon.step(StepInput(t, ego, lane, AgentArray.empty(), AgentArray.empty(),
                                        tls_states, proj, 5.0))
            t += 0.1
        return [i.kind for i in found], mon

    kinds, mon = drive()
    assert kinds == ["stop_sign"] and mon.counters["lights_met"] == 0
    kinds, mon = drive(stop_at=ev.s - 2.25 - 3.0)  # stopped 3 m before the line: may go
    assert kinds == [] and mon.counters["stop_signs_passed"] == 1
    red = {tls: "r" * n}
    assert drive(tls_states=red)[0] == ["red_light"]
    # v_assigned stops the ego at the line until it has stopped, then lets it turn.
    s = ev.s - 2.25 - 0.8  # the front bumper 0.8 m before the line
    p = route.point_at(s)
    proj = route.project(p)
    lights = index.light_states(states)
    args = (index, route, proj, _ego_at(p, route.heading_at(s), 3.0), AgentArray.empty(),
            AgentArray.empty(), lights, CFG)
    assert assigned_speed(*args, light_stops_by_line=turns) == 0.0
    assert assigned_speed(*args, distance_since_stop=0.0, light_stops_by_line=turns) > 1.0
    assert assigned_speed(*args) > 1.0  # without the turn-on-red mask: green, no stop


def _drive(town, density, route_files=None, seed=0, near=25.0):
    """The autopilot's routes (one episode), the lights-channel values drawn while the ego was
    within ``near`` m of the road junction (``C``; ``M`` beside the rail signal) and the light
    states seen meanwhile."""
    from gp3_ros.agents.autopilot import AutopilotAgent
    from gp3_ros.observation.builder import make_observation_builder
    from gp3_ros.world.world import DrivingWorld

    world = DrivingWorld(town=town, density=density, seed=seed, ego_driver="sumo",
                         route_files=route_files)
    builder = make_observation_builder(town)
    ch = builder.channels.index("lights_t0")
    net = world.index.net
    centre = np.array(net.getNode("M" if net.hasNode("M") else "C").getCoord()[:2])
    agent = AutopilotAgent(seed)
    state = world.reset(seed=seed)
    agent.reset(state)
    builder.reset()
    info, values, lights_seen = {}, set(), set()
    try:
        for _ in range(3000):
            r = world.step(agent.act(state, info))
            state, info = r.state, r.info
            builder.update(state)
            if np.hypot(*(state.ego.xy - centre)) < near:
                lights_seen |= set(state.lights.state.tolist())
                values |= set(np.unique(builder.build().bev[ch]).tolist()) - {0}
            if r.terminated or r.truncated:
                break
        return world.route_logs, values, lights_seen
    finally:
        world.close()


@pytest.mark.slow
@pytest.mark.parametrize("kind", NODE_TYPES)
def test_the_autopilot_drives_every_junction_type_and_the_bev_draws_it(nets, cache, kind):
    logs, values, _ = _drive(T.town_from_net(nets[kind]), "empty")
    assert [l.ended_by for l in logs] == ["arrived"], [(l.ended_by, l.infractions) for l in logs]
    assert not logs[0].infractions
    allowed = BEV_VALUES.get(kind, set())
    assert values <= allowed, (kind, values)
    assert bool(values) == bool(allowed), (kind, values)


@pytest.mark.slow
def test_a_closed_rail_crossing_is_a_red_light(nets, tmp_path, cache):
    # One train a minute from 24 s on: the ego starts after the 20 s warm-up, and SUMO closes
    # the crossing ahead of the train while the ego approaches.
    trains = tmp_path / "trains.rou.xml"
    trains.write_text('<routes><vType id="train" vClass="rail" length="60" maxSpeed="25"/>'
                      '<route id="rail" edges="NC CS"/><flow id="t" type="train" begin="24" '
                      'end="3600" period="60" route="rail"/></routes>')
    town = T.town_from_net(nets["rail_crossing"])
    seen_any = set()
    for seed in range(6):  # a train closes the crossing while the ego is near it
        logs, values, seen = _drive(town, "empty", route_files=[trains], seed=seed)
        assert [l.ended_by for l in logs] == ["arrived"] and not logs[0].infractions
        seen_any |= seen
        if LIGHT_RED in seen:
            assert RED in values  # drawn red in the BEV
            break
    assert LIGHT_RED in seen_any
    # Without trains it stays open.
    _, values, seen = _drive(town, "empty")
    assert seen == {LIGHT_GREEN} and values == {GREEN}
