"""v_assigned hazards: which pedestrians are in the ego's way, and yielding to junction foes."""

import numpy as np
import pytest

from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, AgentArray, EgoState
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.assigned_speed import assigned_speed_detail, corridor_gaps
from gp3_ros.rules.route import build_route

CFG = load_rules_config()
EGO_LENGTH = 4.5


def _ego_at(route, s, v=8.0):
    p = route.point_at(s)
    h = route.heading_at(s)
    return EgoState(p[0], p[1], h, v, v, 0.0, 0.0, 0.0, 0.0, EGO_LENGTH, 1.9), route.project(p)


def _agents(xy, yaw=0.0, speed=0.0, length=0.5, width=0.5):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    return AgentArray(np.arange(n, dtype=np.int64), xy, np.full(n, float(yaw)),
                      np.full(n, float(speed)), np.full(n, float(length)),
                      np.full(n, float(width)))


def _beside(route, s, lateral):
    h = route.heading_at(s)
    return route.point_at(s) + lateral * np.array([-np.sin(h), np.cos(h)])


@pytest.fixture(scope="module")
def east(grid):
    """Eastwards along the grid's bottom row, straight through the signalised T-junction B0:
    sidewalk on the right of the lane, a crossing just before the junction."""
    return build_route(grid, ["A0B0", "B0C0"])


def _detail(grid, route, ego, proj, vehicles=None, pedestrians=None):
    greens = np.full(len(grid.light_lines), LIGHT_GREEN, np.int8)
    return assigned_speed_detail(grid, route, proj, ego,
                                 vehicles if vehicles is not None else AgentArray.empty(),
                                 pedestrians if pedestrians is not None else AgentArray.empty(),
                                 greens, CFG)


def test_pedestrians_at_the_kerb_are_not_in_the_way(grid, east):
    c = CFG.assigned_speed
    ego, proj = _ego_at(east, 40.0)
    free, cause, _ = _detail(grid, east, ego, proj)
    assert cause in ("limit", "turn")
    s_ped = 40.0 + EGO_LENGTH / 2 + 10.0
    # On the sidewalk right of the lane, inside the (wide) pedestrian corridor.
    sidewalk = _agents(_beside(east, s_ped, -2.2))
    assert not grid.pedestrian_exposed(sidewalk.xy)[0]
    assert len(corridor_gaps(east, proj, ego, sidewalk, c.pedestrian_corridor_half_width_m,
                             c.pedestrian_slow_m)) == 1  # the corridor alone would count it
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=sidewalk)
    assert cause != "pedestrian" and v == pytest.approx(free)
    # On the walking area at the corner before the crossing, as people wait for their light.
    corner = None
    for li in grid.lanes.values():
        if li.function == "walkingarea" and li.id.startswith(":B0_w"):
            for s in np.arange(80.0, 95.0, 0.5):
                for lat in (-1.8, -2.2, -2.4):
                    p = _beside(east, s, lat)
                    if np.hypot(*(li.shape - p).T).min() < 1.5 and \
                            not grid.pedestrian_exposed(p[None])[0]:
                        corner = p
                        break
                if corner is not None:
                    break
    assert corner is not None
    ego, proj = _ego_at(east, 65.0)
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=_agents(corner))
    assert cause != "pedestrian"


def test_pedestrians_on_the_carriageway_or_crossing_ahead_hold_the_ego(grid, east):
    c = CFG.assigned_speed
    ego, proj = _ego_at(east, 40.0)
    v_lim = min(east.speed_limit[proj.index + 1], c.v_max_mps)
    on_lane = _agents(_beside(east, 40.0 + EGO_LENGTH / 2 + 10.0 + 0.25, -0.5))
    v, cause, d = _detail(grid, east, ego, proj, pedestrians=on_lane)
    assert cause == "pedestrian" and d == pytest.approx(10.0, abs=1e-6)
    assert v == pytest.approx(v_lim * (10.0 - c.pedestrian_stop_m) /
                              (c.pedestrian_slow_m - c.pedestrian_stop_m))
    # On the crossing in front of the junction, walking across the ego's lane.
    crossing = next(li for li in grid.lanes.values() if li.function == "crossing" and
                    np.abs(li.shape[:, 0] - 94.8).max() < 0.5)
    p = np.array([crossing.shape[0, 0], -1.0])
    assert grid.pedestrian_exposed(p[None])[0]
    ego, proj = _ego_at(east, 75.0)
    v, cause, d = _detail(grid, east, ego, proj, pedestrians=_agents(p, yaw=-np.pi / 2,
                                                                     speed=1.2))
    assert cause == "pedestrian" and 0 < d < 20 and v < v_lim


def test_pedestrians_beside_or_behind_the_ego_do_not_hold_it(grid, east):
    ego, proj = _ego_at(east, 40.0, v=0.0)
    free, _, _ = _detail(grid, east, ego, proj)
    # On the carriageway, level with the ego's front half (negative free gap), 1.6 m to its
    # left: the ego drives past, it does not run into them.
    for ds in (0.5, 1.5, 2.0):
        beside = _agents(_beside(east, 40.0 + ds, 1.6))
        assert grid.pedestrian_exposed(beside.xy)[0]
        v, cause, _ = _detail(grid, east, ego, proj, pedestrians=beside)
        assert cause != "pedestrian" and v == pytest.approx(free), ds
    behind = _agents(_beside(east, 36.0, -0.5))
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=behind)
    assert cause != "pedestrian"
    # The same person 1 m ahead of the bumper holds it.
    ahead = _agents(_beside(east, 40.0 + EGO_LENGTH / 2 + 1.25, 1.6))
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=ahead)
    assert cause == "pedestrian" and v == 0.0


# ------------------------------------------------------------------------------ junction foes

def _netconvert(path, junction_type):
    import subprocess
    from pathlib import Path

    import sumo

    d = path.parent
    (d / "x.nod.xml").write_text(
        f'<nodes><node id="C" x="0" y="0" type="{junction_type}"/>'
        '<node id="W" x="-200" y="0"/><node id="E" x="200" y="0"/>'
        '<node id="N" x="0" y="200"/><node id="S" x="0" y="-200"/></nodes>')
    edges = [("WC", "W", "C", 3), ("CE", "C", "E", 3), ("EC", "E", "C", 3), ("CW", "C", "W", 3),
             ("NC", "N", "C", 1), ("CS", "C", "S", 1), ("SC", "S", "C", 1), ("CN", "C", "N", 1)]
    (d / "x.edg.xml").write_text("<edges>" + "".join(
        f'<edge id="{e}" from="{a}" to="{b}" priority="{p}" numLanes="1" speed="13.89"/>'
        for e, a, b, p in edges) + "</edges>")
    exe = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
    subprocess.run([str(exe), "-n", str(d / "x.nod.xml"), "-e", str(d / "x.edg.xml"),
                    "--no-turnarounds", "-o", str(path)], check=True, capture_output=True)
    return path


@pytest.fixture(scope="module")
def cross(tmp_path_factory):
    """A 4-arm junction: W-E is the major road, N-S the minor one (priority rules, no lights)."""
    from gp3_ros.rules.road_index import RoadIndex

    return RoadIndex.from_net(_netconvert(tmp_path_factory.mktemp("cross") / "cross.net.xml",
                                          "priority"))


@pytest.fixture(scope="module")
def cross_tls(tmp_path_factory):
    from gp3_ros.rules.road_index import RoadIndex

    return RoadIndex.from_net(_netconvert(tmp_path_factory.mktemp("tls") / "tls.net.xml",
                                          "traffic_light"))


def _entry_s(route):
    """Route arc length of the stop line (start of the first internal lane)."""
    i = next(i for i, lid in enumerate(route.lane_ids) if str(lid).startswith(":"))
    return float(route.s[i - 1])


def _ego_before_line(route, d, v):
    return _ego_at(route, _entry_s(route) - d - EGO_LENGTH / 2, v)


def _car_before_line(index, lane, d, v, length=4.5):
    """A car on ``lane`` with its front ``d`` m before the lane's end (its stop line), or past
    it into the junction when negative."""
    shape = index.lanes[lane].shape
    u = (shape[-1] - shape[-2]) / np.hypot(*(shape[-1] - shape[-2]))
    p = shape[-1] - (d + length / 2) * u
    return _agents(p, yaw=np.arctan2(u[1], u[0]), speed=v, length=length, width=1.8)


def _v(index, route, ego, proj, cars, lights=None):
    if lights is None:
        lights = np.full(len(index.light_lines), LIGHT_GREEN, np.int8)
    return assigned_speed_detail(index, route, proj, ego, cars, AgentArray.empty(), lights, CFG)


def test_minor_road_yields_to_major_road_traffic(cross):
    route = build_route(cross, ["NC", "CS"])
    ego, proj = _ego_before_line(route, 15.0, 8.0)
    free, cause, _ = _v(cross, route, ego, proj, AgentArray.empty())
    assert cause in ("limit", "turn")
    v, cause, d = _v(cross, route, ego, proj, _car_before_line(cross, "WC_0", 30.0, 13.0))
    assert cause == "yield" and d == pytest.approx(15.0, abs=0.5) and v < free
    # Waiting at the line: a car 40 m out at 13 m/s arrives before the ego has crossed ...
    ego, proj = _ego_before_line(route, 0.9, 0.0)
    v, cause, _ = _v(cross, route, ego, proj, _car_before_line(cross, "EC_0", 40.0, 13.0))
    assert cause == "yield" and v == 0.0
    # ... while a stopped one, one that has crossed and an empty road let the ego go.
    for cars in (_car_before_line(cross, "EC_0", 0.5, 0.0),
                 _car_before_line(cross, "CW_0", 30.0 - cross.lanes["CW_0"].length, 13.0),
                 AgentArray.empty()):
        v, cause, _ = _v(cross, route, ego, proj, cars)
        assert cause != "yield" and v > 0.0


def test_major_road_does_not_yield_unless_the_foe_cannot_stop(cross):
    route = build_route(cross, ["WC", "CE"])
    ego, proj = _ego_before_line(route, 15.0, 10.0)
    # A minor-road car that can still stop at its line: the ego has priority.
    _, cause, _ = _v(cross, route, ego, proj, _car_before_line(cross, "NC_0", 25.0, 8.0))
    assert cause != "yield"
    # One 4 m before its line at 12 m/s cannot stop (16 m at 4.5 m/s^2): it is let pass.
    _, cause, _ = _v(cross, route, ego, proj, _car_before_line(cross, "NC_0", 4.0, 12.0))
    assert cause == "yield"


def test_left_turn_yields_to_oncoming_traffic(cross, cross_tls):
    for index in (cross, cross_tls):
        left = build_route(index, ["WC", "CN"])
        straight = build_route(index, ["WC", "CE"])
        oncoming = _car_before_line(index, "EC_0", 35.0, 13.0)
        ego, proj = _ego_before_line(left, 12.0, 6.0)
        _, cause, _ = _v(index, left, ego, proj, oncoming)
        assert cause == "yield", index.net_path
        ego, proj = _ego_before_line(straight, 12.0, 6.0)
        _, cause, _ = _v(index, straight, ego, proj, oncoming)
        assert cause != "yield", index.net_path
    # Signalised: when the oncoming traffic has red (protected left turn), no yielding.
    ego, proj = _ego_before_line(build_route(cross_tls, ["WC", "CN"]), 12.0, 6.0)
    lights = np.full(len(cross_tls.light_lines), LIGHT_GREEN, np.int8)
    lights[[i for i, lane in enumerate(cross_tls.light_lane) if lane == "EC_0"]] = LIGHT_RED
    _, cause, _ = _v(cross_tls, build_route(cross_tls, ["WC", "CN"]), ego, proj, oncoming,
                     lights)
    assert cause != "yield"


def test_committed_ego_does_not_stop_in_the_conflict(cross):
    route = build_route(cross, ["NC", "CS"])
    major = _car_before_line(cross, "WC_0", 30.0, 13.0)
    # 3 m before the line at 12 m/s (12 m to stop at 6 m/s^2) and no room before the
    # conflict point either: it drives on.
    ego, proj = _ego_before_line(route, 3.0, 12.0)
    _, cause, _ = _v(cross, route, ego, proj, major)
    assert cause != "yield"
    # Slow enough to stop before the conflict point after the line: it waits there.
    ego, proj = _ego_before_line(route, -1.0, 2.0)
    v, cause, d = _v(cross, route, ego, proj, major)
    assert cause == "yield" and d > 0.0


def test_the_ego_does_not_enter_a_junction_it_cannot_leave(cross):
    route = build_route(cross, ["WC", "CE"])
    ego, proj = _ego_before_line(route, 10.0, 6.0)
    exit_len = cross.lanes["CE_0"].length
    # A car stopped 2 m after the junction: no room for the ego there.
    queued = _car_before_line(cross, "CE_0", exit_len - 2.0 - 4.5, 0.0)
    v, cause, d = _v(cross, route, ego, proj, queued)
    assert cause == "box" and d == pytest.approx(10.0, abs=0.5)
    # Room for the ego (15 m), or the car drives off: the ego goes.
    for cars in (_car_before_line(cross, "CE_0", exit_len - 15.0 - 4.5, 0.0),
                 _car_before_line(cross, "CE_0", exit_len - 2.0 - 4.5, 10.0)):
        _, cause, _ = _v(cross, route, ego, proj, cars)
        assert cause != "box"
