"""v_assigned's merge rule: a lane change of the route waits for a gap on the lane changed into.

The traced failure (town04, the 28 training-town routes, route 4): the follower merged from an
on-ramp's added lane into the lane beside it while a car that had just moved there closed from
behind at 12-17 m/s against the ego's 11.8; SUMO's driver could not know the ego was about to
change lanes and ran into it. The network here: a straight two-lane edge whose next edge is
reached only from its left lane, so a route that starts on the right lane changes lanes in the
middle half of the edge (``build_route``'s blend, 50-150 m)."""

import dataclasses
import subprocess
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.core.state import LIGHT_GREEN, AgentArray, EgoState
from gp3_ros.rules.assigned_speed import assigned_speed_detail, lane_changes
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.route import build_route

CFG = load_rules_config()
EGO_LENGTH, EGO_WIDTH = 4.5, 1.9


@pytest.fixture(scope="module")
def ramp(tmp_path_factory):
    import sumo

    from gp3_ros.rules.road_index import RoadIndex

    d = tmp_path_factory.mktemp("merge")
    (d / "m.nod.xml").write_text('<nodes><node id="A" x="0" y="0"/><node id="B" x="200" y="0"/>'
                                 '<node id="C" x="400" y="0"/></nodes>')
    (d / "m.edg.xml").write_text(
        '<edges><edge id="AB" from="A" to="B" numLanes="2" speed="13.89"/>'
        '<edge id="BC" from="B" to="C" numLanes="1" speed="13.89"/></edges>')
    (d / "m.con.xml").write_text('<connections><connection from="AB" to="BC" fromLane="1" '
                                 'toLane="0"/></connections>')
    out = d / "m.net.xml"
    subprocess.run([str(Path(sumo.SUMO_HOME) / "bin" / "netconvert"), "-n", str(d / "m.nod.xml"),
                    "-e", str(d / "m.edg.xml"), "-x", str(d / "m.con.xml"), "--no-turnarounds",
                    "-o", str(out)], check=True, capture_output=True)
    index = RoadIndex.from_net(out)
    return index, build_route(index, ["AB", "BC"], start_lane="AB_0")


def _ego(route, s, v):
    p = route.point_at(s)
    return EgoState(p[0], p[1], route.heading_at(s), v, v, 0.0, 0.0, 0.0, 0.0, EGO_LENGTH,
                    EGO_WIDTH), route.project(p)


def _car(index, lane, x, v):
    """A car centred at ``x`` m along ``lane`` (straight, eastwards) at ``v`` m/s."""
    y = float(index.lanes[lane].shape[0][1])
    return AgentArray(np.zeros(1, np.int64), np.array([[x, y]]), np.zeros(1), np.full(1, v),
                      np.full(1, 4.5), np.full(1, 1.8))


def _v(index, route, ego, proj, cars, cfg=CFG):
    greens = np.full(len(index.light_lines), LIGHT_GREEN, np.int8)
    return assigned_speed_detail(index, route, proj, ego, cars, AgentArray.empty(), greens, cfg)


def test_the_route_changes_lanes_in_the_middle_half_of_the_edge(ramp):
    index, route = ramp
    (ch,) = lane_changes(route, index, CFG.assigned_speed.merge_lookback_m)
    assert (ch.from_lane, ch.lane) == ("AB_0", "AB_1")
    assert 45.0 < ch.s_begin < 55.0 and 145.0 < ch.s_end < 155.0
    # The ego's side reaches the left lane once its centre has moved 0.65 m of the 3.2 m.
    assert ch.s_begin < ch.s_enter(EGO_WIDTH) < 0.5 * (ch.s_begin + ch.s_end)


def test_a_car_closing_from_behind_on_the_lane_changed_into_holds_the_ego(ramp):
    index, route = ramp
    ch = lane_changes(route, index, CFG.assigned_speed.merge_lookback_m)[0]
    s = ch.s_enter(EGO_WIDTH) - 15.0 - EGO_LENGTH / 2  # ego front 15 m before it, 10 m/s
    ego, proj = _ego(route, s, 10.0)
    free, cause, _ = _v(index, route, ego, proj, AgentArray.empty())
    assert cause == "limit"
    x = float(ego.x)
    # 14 m/s, 12 m behind the ego's centre: needs 2.5 + 14 + (196 - 100) / 9 = 27 m.
    v, cause, d = _v(index, route, ego, proj, _car(index, "AB_1", x - 12.0, 14.0))
    assert cause == "merge" and v < free and d == pytest.approx(15.0, abs=0.6)
    # beside the ego, slower than it: no gap either
    v, cause, _ = _v(index, route, ego, proj, _car(index, "AB_1", x - 1.0, 6.0))
    assert cause == "merge"


def test_a_gap_a_car_on_the_ego_lane_or_one_ahead_do_not(ramp):
    index, route = ramp
    ch = lane_changes(route, index, CFG.assigned_speed.merge_lookback_m)[0]
    ego, proj = _ego(route, ch.s_enter(EGO_WIDTH) - 10.0 - EGO_LENGTH / 2, 10.0)
    x = float(ego.x)
    for car in (_car(index, "AB_1", x - 30.0, 10.0),  # 25.5 m free, needs 12.5
                _car(index, "AB_1", x - 75.0, 25.0),  # beyond the 60 m look-back
                _car(index, "AB_0", x - 8.0, 14.0),  # behind on the ego's own lane
                _car(index, "AB_1", x + 8.0, 10.0)):  # ahead: the vehicle rule's
        assert _v(index, route, ego, proj, car)[1] != "merge"


def test_an_ego_already_into_the_change_completes_it(ramp):
    index, route = ramp
    ch = lane_changes(route, index, CFG.assigned_speed.merge_lookback_m)[0]
    c = CFG.assigned_speed
    # front 3 m past the point where its side enters the lane: committed
    ego, proj = _ego(route, ch.s_enter(EGO_WIDTH) + c.merge_commit_m + 1.0 - EGO_LENGTH / 2, 5.0)
    assert _v(index, route, ego, proj, _car(index, "AB_1", float(ego.x) - 12.0, 14.0))[1] != \
        "merge"
    # 5 m before it at 12 m/s: cannot stop there at 6 m/s^2 (12 m): committed as well
    ego, proj = _ego(route, ch.s_enter(EGO_WIDTH) - 5.0 - EGO_LENGTH / 2, 12.0)
    assert _v(index, route, ego, proj, _car(index, "AB_1", float(ego.x) - 12.0, 14.0))[1] != \
        "merge"


def test_the_rule_can_be_switched_off(ramp):
    index, route = ramp
    ch = lane_changes(route, index, CFG.assigned_speed.merge_lookback_m)[0]
    ego, proj = _ego(route, ch.s_enter(EGO_WIDTH) - 15.0 - EGO_LENGTH / 2, 10.0)
    off = dataclasses.replace(CFG, assigned_speed=dataclasses.replace(CFG.assigned_speed,
                                                                      merge_enabled=False))
    car = _car(index, "AB_1", float(ego.x) - 12.0, 14.0)
    assert _v(index, route, ego, proj, car, off)[1] != "merge"
