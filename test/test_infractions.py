"""Infraction detection: SAT unit tests and scripted ego drives on generated networks."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.core.state import AgentArray, EgoState
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.infractions import InfractionMonitor, StepInput, boxes_overlap
from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import RouteProjection, plan_route
from netgen import netgenerate

CFG = load_rules_config()


@pytest.fixture(scope="module")
def allway(tmp_path_factory):
    d = tmp_path_factory.mktemp("nets")
    return RoadIndex.from_net(netgenerate(
        d / "allway.net.xml", "--grid", "--grid.number", "3", "--grid.length", "100",
        "--default-junction-type", "allway_stop", "--sidewalks.guess"))


def agents(xy, yaw, length, width) -> AgentArray:
    xy = np.asarray(xy, float).reshape(-1, 2)
    n = len(xy)
    f = lambda v: np.broadcast_to(np.asarray(v, float), (n,)).copy()
    return AgentArray(np.arange(n, dtype=np.int64) + 10, xy, f(yaw), np.zeros(n), f(length),
                      f(width))


def ego_at(x, y, yaw, v=0.0, length=4.5, width=1.9) -> EgoState:
    return EgoState(x, y, yaw, v, v, 0.0, 0.0, 0.0, 0.0, length, width)


def route_with(index, kind, min_len=200.0):
    for seed in range(50):
        r = plan_route(index, np.random.default_rng(seed), min_len)
        if getattr(r, kind):
            return r
    raise AssertionError(f"no route with {kind}")


class Driver:
    """Scripted ego along a route: pose from arc length, lateral offset and yaw offset."""

    def __init__(self, index, route, cfg=CFG):
        self.index, self.route = index, route
        self.mon = InfractionMonitor(index, cfg)
        self.mon.reset(route)
        self.t, self.hint, self.found = 0.0, None, []

    def step(self, s, v, lateral=0.0, yaw_off=0.0, tls="G", vehicles=None, pedestrians=None,
             v_assigned=8.0, ego_lane=None, states=None):
        r = self.route
        p = r.point_at(s)
        h = r.heading_at(s)
        p = p + lateral * np.array([-np.sin(h), np.cos(h)])
        ego = ego_at(p[0], p[1], h + yaw_off, v)
        proj = r.project(p, self.hint)
        self.hint = proj.index
        if ego_lane is None:  # SUMO reports the lane under the front bumper
            ego_lane = r.lane_ids[r.index_at(s + ego.length / 2) + 1]
        if states is None:
            states = {t: tls * 64 for t in self.index.tls_ids}
        inp = StepInput(self.t, ego, ego_lane, vehicles or AgentArray.empty(),
                        pedestrians or AgentArray.empty(), states, proj, v_assigned)
        out = self.mon.step(inp)
        self.found += out
        self.t += 0.1
        return out

    def kinds(self):
        return [i.kind for i in self.found]


# ------------------------------------------------------------------------------------ SAT

def test_sat_overlap_touch_separate_rotated():
    L, W = 4.0, 2.0
    c = np.zeros(2)
    # Axis aligned: overlapping, exactly touching, separated by 1 cm.
    hit = boxes_overlap(c, 0.0, L, W, [[3.0, 0.0], [4.0, 0.0], [4.01, 0.0], [0.0, 2.0],
                                       [0.0, 2.01]], np.zeros(5), np.full(5, L), np.full(5, W))
    assert hit.tolist() == [True, True, False, True, False]
    # A 45-degree box whose bounding box overlaps the ego but the boxes do not.
    d = 2.0 + np.sqrt(2) * 0.5 + 0.05  # corner of a 1x1 diamond just beyond the ego's front
    assert not boxes_overlap(c, 0.0, L, W, [[d, 0.0]], [np.pi / 4], [1.0], [1.0])[0]
    assert boxes_overlap(c, 0.0, L, W, [[d - 0.1, 0.0]], [np.pi / 4], [1.0], [1.0])[0]
    # Rotated ego: a box beside the rotated ego's side.
    yaw = np.pi / 2  # ego points north: it is 2 m wide in x
    assert boxes_overlap(c, yaw, L, W, [[1.9, 0.0]], [yaw], [L], [W])[0]
    assert not boxes_overlap(c, yaw, L, W, [[2.1, 0.0]], [yaw], [L], [W])[0]
    assert boxes_overlap(c, yaw, L, W, [[0.0, 3.9]], [yaw], [L], [W])[0]
    # Crossing at right angles (T-bone).
    assert boxes_overlap(c, 0.0, L, W, [[0.0, 2.9]], [np.pi / 2], [L], [W])[0]
    assert not boxes_overlap(c, 0.0, L, W, [[0.0, 3.1]], [np.pi / 2], [L], [W])[0]
    assert boxes_overlap(c, 0.0, L, W, np.zeros((0, 2)), [], [], []).shape == (0,)


def test_collisions_with_vehicles_and_pedestrians(grid):
    mon = InfractionMonitor(grid, CFG)
    mon.reset(None)
    lane = grid.lanes["A0A1_1"]
    p = lane.shape.mean(axis=0)
    ego = ego_at(p[0], p[1], np.pi / 2, 5.0)
    proj = RouteProjection(0.0, 0.0, np.pi / 2, 0, 0.0)

    def step(t, veh, ped):
        return mon.step(StepInput(t, ego, "A0A1_1", veh, ped, {}, proj, 5.0))

    assert step(0.0, AgentArray.empty(), AgentArray.empty()) == []
    far = agents([p + [0, 30], p + [50, 0]], np.pi / 2, 4.5, 1.9)
    assert step(0.1, far, AgentArray.empty()) == []
    rear = agents([p + [0, 4.0], p + [0, 30]], np.pi / 2, 4.5, 1.9)  # 0.5 m overlap
    out = step(0.2, rear, AgentArray.empty())
    assert [i.kind for i in out] == ["collision_vehicle"] and out[0].detail == "agent 10"
    assert step(0.3, rear, AgentArray.empty()) == []  # same contact: reported once
    # A pedestrian without size data touching the ego's front corner (min size 0.5 m box).
    ped = agents([p + [1.1, 2.4]], 0.0, 0.0, 0.0)
    out = step(0.4, rear, ped)
    assert [i.kind for i in out] == ["collision_pedestrian"]
    ped_far = agents([p + [1.5, 2.8]], 0.0, 0.0, 0.0)
    assert step(0.5, AgentArray.empty(), ped_far) == []


# ------------------------------------------------------------------------------ scenarios

def test_red_light_running_detected(grid):
    r = route_with(grid, "light_events")
    ev = r.light_events[0]
    d = Driver(grid, r)
    s = max(ev.s - 30.0, 0.0)
    while s < ev.s + 10.0:
        d.step(s, 8.0, tls="r")
        s += 0.8
    assert d.kinds() == ["red_light"]
    inf = d.found[0]
    tls, link = grid.via_tls[ev.via]
    assert ev.via in inf.detail and tls in inf.detail
    # Detected when the front bumper crosses the stop line.
    front = np.hypot(inf.x - r.point_at(ev.s)[0], inf.y - r.point_at(ev.s)[1])
    assert abs(front - 2.25) < 1.0
    assert d.mon.counters["lights_met"] == 1 and d.mon.counters["lights_passed"] == 0


def test_a_front_stopped_at_the_stop_line_has_not_entered(grid):
    """SUMO's driver stops on red with its front exactly at the stop line, which the route's
    arc length put 3.5 mm past it (a red light charged to the autopilot on a generated city):
    within stop_line_tolerance_m that is no entry; 10 cm on, it is."""
    r = route_with(grid, "light_events")
    ev = r.light_events[0]
    d = Driver(grid, r)
    stop = ev.s + 0.0035 - 2.25  # the centre, the front 3.5 mm past the line
    s = max(stop - 30.0, 0.0)
    while s < stop:
        d.step(s, 8.0, tls="r")
        s += 0.8
    for _ in range(20):
        d.step(stop, 0.0, tls="r")
    assert d.kinds() == []
    d.step(stop + 0.10, 1.0, tls="r")
    assert d.kinds() == ["red_light"]


@pytest.mark.parametrize("state", ["G", "g", "y"])
def test_green_or_yellow_is_no_violation(grid, state):
    r = route_with(grid, "light_events")
    d = Driver(grid, r)
    s = 0.0
    while s < r.length - 3:
        d.step(s, 8.0, tls=state)
        s += 0.8
    assert d.kinds() == []
    assert d.mon.counters["lights_met"] == len(r.light_events) == \
        d.mon.counters["lights_passed"]


def test_red_light_by_sumo_lane_only(grid):
    """Detector (a): SUMO's lane of the ego goes from the incoming lane to the via-lane."""
    via = next(v for v in grid.via_tls if len(grid.vias_of_lane[grid.via_from[v]]) > 1)
    frm = grid.via_from[via]
    tls, link = grid.via_tls[via]
    p = grid.lanes[frm].shape[-1]
    yaw = grid.lane_tangent(frm, p)
    p = p - 2.5 * np.array([np.cos(yaw), np.sin(yaw)])
    ego = ego_at(p[0], p[1], yaw, 6.0)
    proj = RouteProjection(0.0, 0.0, 0.0, 0, 0.0)
    other = [grid.via_tls[v][1] for v in grid.vias_of_lane[frm] if v != via]

    def kinds(states):
        mon = InfractionMonitor(grid, CFG)
        mon.reset(None)
        out = []
        for t, lane in ((0.0, frm), (0.1, via)):
            out += mon.step(StepInput(t, ego, lane, AgentArray.empty(), AgentArray.empty(),
                                      states, proj, 6.0))
        return [i.kind for i in out], mon.counters

    k, c = kinds({tls: "r" * 64})
    assert k == ["red_light"] and c["lights_met"] == 1 and c["lights_passed"] == 0
    k, c = kinds({tls: "G" * 64})
    assert k == [] and c["lights_met"] == c["lights_passed"] == 1
    # Only the reported link red, another link of the same approach green: SUMO's mapping of a
    # moved ego cannot tell which link it takes, so this is not judged a violation.
    mixed = ["r" if k == link else ("G" if k in other else "r") for k in range(64)]
    k, _ = kinds({tls: "".join(mixed)})
    assert k == []


def test_on_route_the_route_link_is_judged(grid):
    """SUMO maps the ego to another via-lane of the same approach (red) while the route's link is
    green: no violation, the route detector judges the link actually driven."""
    for seed in range(50):
        r = plan_route(grid, np.random.default_rng(seed), 200.0)
        evs = [e for e in r.light_events if len(grid.vias_of_lane[grid.via_from[e.via]]) > 1]
        if evs:
            break
    ev = evs[0]
    frm = grid.via_from[ev.via]
    wrong = next(v for v in grid.vias_of_lane[frm] if v != ev.via)
    tls, link = grid.via_tls[ev.via]
    states = {t: "G" * 64 for t in grid.tls_ids}
    states[tls] = "".join("G" if k == link else "r" for k in range(64))
    d = Driver(grid, r)
    s = ev.s - 20.0
    while s < ev.s + 8.0:
        front = s + 2.25
        lane = frm if front < ev.s else wrong
        d.step(s, 8.0, ego_lane=lane, states=states)
        s += 0.8
    assert d.kinds() == []
    assert d.mon.counters["lights_met"] == 1 == d.mon.counters["lights_passed"]


def _drive_with_stops(d, route, v_max=8.0, decel=3.0, wait_s=1.0, stop_gap=1.5):
    """Drive the route, stopping before each stop-sign line (front bumper stop_gap before it)."""
    s, v = 0.0, 0.0
    targets = [ev.s - 2.25 - stop_gap for ev in route.stop_events]
    waited = 0.0
    while s < route.length - 3:
        ahead = [x for x in targets if x >= s - 1e-6]
        if ahead:
            dist = ahead[0] - s
            v = min(v_max, v + 2.0 * 0.1, np.sqrt(2 * decel * max(dist, 0.0)))
            if dist < 0.05:
                v = 0.0
                waited += 0.1
                if waited >= wait_s:
                    targets.remove(ahead[0])
                    waited = 0.0
        else:
            v = min(v_max, v + 0.2)
        d.step(s, v)
        s += v * 0.1


def test_stop_sign_running_and_obeying(allway):
    r = route_with(allway, "stop_events")
    d = Driver(allway, r)
    s = 0.0
    while s < r.stop_events[0].s + 5:
        d.step(s, 6.0)
        s += 0.6
    assert d.kinds() == ["stop_sign"]
    d2 = Driver(allway, r)
    _drive_with_stops(d2, r)
    assert d2.kinds() == []
    assert d2.mon.counters["stop_signs_met"] == len(r.stop_events) == \
        d2.mon.counters["stop_signs_passed"]


def test_stop_too_far_before_the_line_is_running(allway):
    r = route_with(allway, "stop_events")
    d = Driver(allway, r)
    _drive_with_stops(d, r, stop_gap=CFG.infractions.stop_approach_m + 3.0)
    assert "stop_sign" in d.kinds()


def test_route_deviation(grid):
    r = route_with(grid, "light_events")
    d = Driver(grid, r)
    assert d.step(50.0, 5.0, lateral=3.0) == []
    out = d.step(50.5, 5.0, lateral=4.0)
    assert [i.kind for i in out] == ["route_deviation"]


def test_wrong_way_needs_duration(grid):
    r = route_with(grid, "light_events")
    # Stay on the first lane of the route (12 steps of 0.5 m backwards from s = 40 m).
    assert not grid.is_internal(r.lane_ids[r.index_at(40.0) + 1])
    assert r.lane_ids[r.index_at(30.0) + 1] == r.lane_ids[r.index_at(45.0) + 1]
    d = Driver(grid, r)
    for k in range(5):  # 0.5 s reversed: not yet
        d.step(40.0 - 0.5 * k, 5.0, yaw_off=np.pi)
    assert d.kinds() == []
    for k in range(5, 12):
        d.step(40.0 - 0.5 * k, 5.0, yaw_off=np.pi)
    assert d.kinds() == ["wrong_way"]
    assert d.found[0].time == pytest.approx(1.0)
    # Same with no lane from SUMO (ROS pipeline): the index finds the lane itself.
    d2 = Driver(grid, r)
    for k in range(12):
        d2.step(40.0 - 0.5 * k, 5.0, yaw_off=np.pi, ego_lane="")
    assert d2.kinds() == ["wrong_way"]


def test_blocked_only_without_a_reason_to_wait(grid):
    cfg = dataclasses.replace(CFG, infractions=dataclasses.replace(
        CFG.infractions, blocked_time_s=5.0, blocked_absolute_time_s=20.0))
    r = route_with(grid, "light_events")
    d = Driver(grid, r, cfg)
    for _ in range(49):
        d.step(30.0, 0.0, v_assigned=6.0)
    assert d.kinds() == []
    d.step(30.0, 0.0, v_assigned=6.0)
    d.step(30.0, 0.0, v_assigned=6.0)
    assert d.kinds() == ["blocked"]
    # Waiting with v_assigned = 0 (red light ahead) only hits the absolute limit.
    d = Driver(grid, r, cfg)
    for k in range(150):
        d.step(30.0, 0.0, v_assigned=0.0)
    assert d.kinds() == []
    for k in range(60):
        d.step(30.0, 0.0, v_assigned=0.0)
    assert d.kinds() == ["blocked"]
    # Moving resets the timers.
    d = Driver(grid, r, cfg)
    for k in range(300):
        d.step(30.0 + (k % 40 == 0) * 0.1, 1.0 if k % 40 == 0 else 0.0, v_assigned=6.0)
    assert d.kinds() == []


def test_layout_collision_on_the_sidewalk(grid):
    mon = InfractionMonitor(grid, CFG)
    mon.reset(None)
    proj = RouteProjection(0.0, 0.0, 0.0, 0, 0.0)
    on_road = grid.lanes["A0A1_1"].shape.mean(axis=0)
    sidewalk = grid.lanes["A0A1_0"].shape.mean(axis=0)
    for t, p in ((0.0, on_road), (0.1, sidewalk)):
        out = mon.step(StepInput(t, ego_at(p[0], p[1], np.pi / 2, 3.0), "A0A1_1",
                                 AgentArray.empty(), AgentArray.empty(), {}, proj, 3.0))
        assert [i.kind for i in out] == ([] if t == 0.0 else ["collision_layout"])


def test_vehicle_halt_counter(grid):
    r = route_with(grid, "light_events")
    d = Driver(grid, r)
    p = r.point_at(44.0)  # stops at s = 33.9: 5.6 m free gap to this car
    lead = agents([p], r.heading_at(44.0), 4.5, 1.9)
    s, v = 30.0, 6.0
    while v > 0:
        d.step(s, v, vehicles=lead)
        s += v * 0.1
        v = max(v - 0.5, 0.0)
    d.step(s, 0.0, vehicles=lead)
    assert d.mon.counters["vehicle_halts"] == 1
    assert d.kinds() == []


@pytest.mark.parametrize("seed", range(4))
def test_compliant_drive_reports_nothing(grid, allway, seed):
    for index in (grid, allway):
        r = plan_route(index, np.random.default_rng(seed), 250.0)
        d = Driver(index, r)
        _drive_with_stops(d, r)
        assert d.kinds() == [], [i.detail for i in d.found]
        assert d.mon.counters["lights_met"] == len(r.light_events)


# ------------------------------------------------------------- with SUMO driving (libsumo)

def _sumo_drive(index, route, *, all_red=False, use_route=True, max_steps=3000):
    """SUMO drives a vehicle along ``route``; our monitor watches it. Returns (monitor, kinds,
    max progress)."""
    import math

    import libsumo as ls
    import sumo

    if ls.simulation.isLoaded():
        pytest.fail("another libsumo simulation is still running in this process (a test leaked it)")
    ls.start([str(Path(sumo.SUMO_HOME) / "bin" / "sumo"), "-n", str(index.net_path),
              "--step-length", "0.1", "--no-step-log", "--no-warnings", "--seed", "1",
              "--collision.action", "warn", "--time-to-teleport", "-1"])
    try:
        ls.route.add("mission", route.edges)
        lane_idx = route.lane_ids[0].rsplit("_", 1)[1]
        ls.vehicle.add("ego", "mission", departPos="5", departSpeed="0", departLane=lane_idx)
        if all_red:
            ls.vehicle.setSpeedMode("ego", 0)  # ignore lights and right of way
        mon = InfractionMonitor(index, CFG)
        mon.reset(route if use_route else None)
        kinds, hint, s_max, seen = [], None, 0.0, False
        for _ in range(max_steps):
            if all_red:
                for t in index.tls_ids:
                    n = len(ls.trafficlight.getRedYellowGreenState(t))
                    ls.trafficlight.setRedYellowGreenState(t, "r" * n)
            ls.simulationStep()
            if "ego" not in ls.vehicle.getIDList():
                if seen:
                    break
                continue
            seen = True
            fx, fy = ls.vehicle.getPosition("ego")
            yaw = math.radians(90.0 - ls.vehicle.getAngle("ego"))
            length = ls.vehicle.getLength("ego")
            x, y = fx - 0.5 * length * math.cos(yaw), fy - 0.5 * length * math.sin(yaw)
            v = ls.vehicle.getSpeed("ego")
            ego = ego_at(x, y, yaw, v, length, ls.vehicle.getWidth("ego"))
            proj = route.project([x, y], hint)
            hint = proj.index
            s_max = max(s_max, proj.s)
            tls = {t: ls.trafficlight.getRedYellowGreenState(t) for t in index.tls_ids}
            out = mon.step(StepInput(ls.simulation.getTime(), ego, ls.vehicle.getLaneID("ego"),
                                     AgentArray.empty(), AgentArray.empty(), tls, proj, v))
            kinds += [i.kind for i in out]
        return mon, kinds, route.progress(s_max)
    finally:
        ls.close()


def test_sumo_driver_is_compliant(grid):
    r = route_with(grid, "light_events", 250.0)
    mon, kinds, progress = _sumo_drive(grid, r)
    assert kinds == []
    assert progress >= 0.99
    assert mon.counters["lights_met"] == len(r.light_events) == mon.counters["lights_passed"]


def test_sumo_red_light_runner_by_real_lane_mapping(grid):
    r = route_with(grid, "light_events", 250.0)
    # Without the route only detector (a) works: SUMO's lane id entering the via-lane.
    _, kinds, _ = _sumo_drive(grid, r, all_red=True, use_route=False, max_steps=600)
    assert "red_light" in kinds
    _, kinds, _ = _sumo_drive(grid, r, all_red=True, use_route=True, max_steps=600)
    assert kinds[0] == "red_light"


def test_pedestrian_at_the_kerb_is_not_hit_by_the_overhang(grid):
    """A pedestrian on the sidewalk 0.3 m inside the ego's side is not hit (kerb overhang); the
    same offset on the road is a collision; deep on the sidewalk is a collision."""
    lane, side = grid.lanes["A0A1_1"], grid.lanes["A0A1_0"]
    y = float(lane.shape.mean(axis=0)[1])
    x_edge = float(max(lane.shape[0, 0], side.shape[0, 0]) - side.width / 2)  # road/sidewalk
    assert not grid.on_drivable(np.array([[x_edge + 0.2, y]]))[0]
    assert grid.on_drivable(np.array([[x_edge - 0.2, y]]))[0]
    proj = RouteProjection(0.0, 0.0, np.pi / 2, 0, 0.0)

    def hit(ego_x, ped_x):
        mon = InfractionMonitor(grid, CFG)
        mon.reset(None)
        ego = ego_at(ego_x, y, np.pi / 2, 3.0)
        ped = agents([[ped_x, y]], 0.0, 0.0, 0.0)
        out = mon.step(StepInput(0.0, ego, "A0A1_1", AgentArray.empty(), ped, {}, proj, 3.0))
        return "collision_pedestrian" in [i.kind for i in out]

    # Ego side 0.35 m over the kerb, pedestrian 0.3 m on the sidewalk: overhang only.
    assert not hit(x_edge + 0.35 - 0.95, x_edge + 0.30)
    # The same geometry with the pedestrian on the road side of the kerb: contact.
    assert hit(x_edge - 0.40 - 0.95 + 0.3, x_edge - 0.40)
    # Ego well onto the sidewalk: contact (and a layout collision, tested elsewhere).
    assert hit(x_edge + 1.2 - 0.95, x_edge + 0.7)


def test_pedestrian_lane_from_sumo_decides_kerb_or_crossing(grid):
    """With SUMO's lane of the person: on a walking area it is at the kerb (only a deep overlap
    hits), on a crossing it is exposed (any contact hits), whatever the 2-D position says."""
    wa = next(li.id for li in grid.lanes.values() if li.function == "walkingarea")
    cr = next(li.id for li in grid.lanes.values() if li.function == "crossing")
    lane = grid.lanes["A0A1_1"]
    p = lane.shape.mean(axis=0)
    proj = RouteProjection(0.0, 0.0, np.pi / 2, 0, 0.0)

    def hit(ped_dx, ped_lane):
        mon = InfractionMonitor(grid, CFG)
        mon.reset(None)
        ego = ego_at(p[0], p[1], np.pi / 2, 3.0)
        ped = agents([p + [ped_dx, 0.0]], 0.0, 0.0, 0.0)
        out = mon.step(StepInput(0.0, ego, "A0A1_1", AgentArray.empty(), ped, {}, proj, 3.0,
                                 pedestrian_lanes=[ped_lane]))
        return "collision_pedestrian" in [i.kind for i in out]

    # 1.05 m right of the ego centre: touches the full box (0.95 + 0.25), not the inset one.
    assert hit(1.05, "") and hit(1.05, cr) and hit(1.05, "A0A1_1")
    assert not hit(1.05, wa) and not hit(1.05, "A0A1_0")
    assert hit(0.3, wa)  # under the car: a collision wherever SUMO thinks the person is
    # The lanes may come as a callable asked only for the people touching the ego.
    mon = InfractionMonitor(grid, CFG)
    mon.reset(None)
    asked = []
    out = mon.step(StepInput(0.0, ego_at(p[0], p[1], np.pi / 2, 3.0), "A0A1_1",
                             AgentArray.empty(), agents([p + [1.05, 0.0], p + [30.0, 0.0]], 0.0,
                                                        0.0, 0.0), {}, proj, 3.0,
                             pedestrian_lanes=lambda i: asked.append(i) or wa))
    assert out == [] and asked == [0]


def test_a_person_sumo_reports_past_its_walking_area_is_judged_on_the_area(grid):
    """SUMO's lateral offset on a walking area can report a waiting person beyond the kerb
    (town03 junction 348: 0.67 m, in the right-turning cars' path): the rule judges the person
    on the walking area SUMO has it on, so a car passing 0.3 m from the reported position, 0.9 m
    from the kerb, covers no one; a person SUMO has on a crossing there is hit."""
    from gp3_ros.rules.infractions import onto_walking_area

    wa = next(li for li in grid.lanes.values() if li.function == "walkingarea"
              and len(li.shape) >= 4)
    a, b = wa.shape[0], wa.shape[1]
    m, t = 0.5 * (a + b), (b - a) / np.hypot(*(b - a))
    n = np.array([t[1], -t[0]])
    if np.allclose(onto_walking_area(m + 0.1 * n, wa.shape), m + 0.1 * n):
        n = -n  # the outward normal of that edge
    person = m + 0.6 * n
    assert np.allclose(onto_walking_area(person, wa.shape, 0.5 * wa.width), m)
    proj = RouteProjection(0.0, 0.0, np.pi / 2, 0, 0.0)

    def hit(lane):
        mon = InfractionMonitor(grid, CFG)
        mon.reset(None)
        c = person + 0.3 * n
        ego = ego_at(c[0], c[1], float(np.arctan2(t[1], t[0])), 3.0)
        out = mon.step(StepInput(0.0, ego, "", AgentArray.empty(), agents([person], 0.0, 0.0, 0.0),
                                 {}, proj, 3.0, pedestrian_lanes=[lane]))
        return "collision_pedestrian" in [i.kind for i in out]

    assert not hit(wa.id)
    assert hit(next(li.id for li in grid.lanes.values() if li.function == "crossing"))


def test_a_corner_grazing_a_few_cm_is_no_vehicle_collision(grid):
    """town04, seed 0 (issue 22's sweep): SUMO's driver waits at a merge's internal junction and
    the merging car's rear corner passes 8 cm into the ego's front: SUMO reports no collision.
    The contact tolerance keeps that out; a real overlap still counts."""
    import dataclasses

    from gp3_ros.core.state import AgentArray as A

    ego = ego_at(1360.09, 494.86, np.radians(-119.28), 0.0, 4.5, 1.8)

    def hits(closer, cfg):  # the other car moved ``closer`` m towards the ego
        p = np.array([1357.88, 490.68])
        p += closer * (ego.xy - p) / np.hypot(*(ego.xy - p))
        veh = A(np.array([11]), p[None], np.array([np.radians(-79.6)]),
                np.array([10.0]), np.array([5.0]), np.array([1.8]))
        mon = InfractionMonitor(grid, cfg)
        mon.reset(None)
        out = mon.step(StepInput(0.0, ego, "", veh, A.empty(), {},
                                 RouteProjection(0.0, 0.0, 0.0, 0, 0.0), 0.0))
        return [i.kind for i in out if i.kind == "collision_vehicle"]

    sharp = dataclasses.replace(CFG, infractions=dataclasses.replace(
        CFG.infractions, vehicle_contact_tolerance_m=0.0))
    assert hits(0.0, sharp) == ["collision_vehicle"]  # the rectangles do touch
    assert hits(0.0, CFG) == []
    assert hits(0.3, CFG) == ["collision_vehicle"]  # 0.3 m further in: a collision


def test_a_car_slid_sideways_at_rest_is_judged_along_its_lane(grid):
    """RiLSA example 2, seed 50 (issue 22's second sweep): SUMO's sublane model slid a stopped
    car from lane 0 into lane 1 at its stop line, and its angle turned 34.5 degrees with the
    slide; the box turned about its front reached into lane 0, where SUMO's driver passed. SUMO
    holds the car along lane 1 and counts no contact: on a normal lane the box follows the lane."""
    from gp3_ros.core.state import AgentArray as A

    lane = grid.lanes["A0A1_1"]
    a, b = lane.shape[0], lane.shape[-1]
    along = (b - a) / np.hypot(*(b - a))
    right = np.array([along[1], -along[0]])
    theta = float(np.arctan2(along[1], along[0]))
    front = a + 0.6 * (b - a)
    phi = theta + np.radians(34.5)  # SUMO's angle after the slide
    centre = front - 2.5 * np.array([np.cos(phi), np.sin(phi)])
    veh = A(np.array([11]), centre[None], np.array([phi]), np.zeros(1), np.array([5.0]),
            np.array([1.8]))
    beside = front - 4.12 * along + 3.3 * right  # the ego passing in the lane to the right
    ego = ego_at(*beside, theta, 13.9, 4.5, 1.8)
    internal = next(k for k, li in grid.lanes.items() if li.internal and li.vehicle)

    def hits(lanes, ego=ego):
        mon = InfractionMonitor(grid, CFG)
        mon.reset(None)
        out = mon.step(StepInput(0.0, ego, "", veh, A.empty(), {},
                                 RouteProjection(0.0, 0.0, 0.0, 0, 0.0), 0.0,
                                 vehicle_lanes=lanes))
        return [i.kind for i in out if i.kind == "collision_vehicle"]

    pos = 0.6 * lane.length
    assert hits(None) == ["collision_vehicle"]  # SUMO's angle: the box reaches the ego
    assert hits(lambda i: ("A0A1_1", pos)) == []  # along its lane: 1.15 m apart
    # inside a junction, or its rear still on the lane before: SUMO's angle (a curve's chord)
    assert hits(lambda i: (internal, 3.0)) == ["collision_vehicle"]
    assert hits(lambda i: ("A0A1_1", 4.0)) == ["collision_vehicle"]
    behind = ego_at(*(front - 7.0 * along), theta, 5.0, 4.5, 1.8)  # nose into its rear
    assert hits(lambda i: ("A0A1_1", pos), behind) == ["collision_vehicle"]
