"""Infractions computed by us from geometry (SUMO's own reports are not trusted).

``InfractionMonitor(index, config)``; ``reset(route)`` at each new mission route;
``step(StepInput) -> list[Infraction]`` every 0.1 s step. Every infraction terminates the episode
(the world does that). Each is reported once at its onset: a collision per newly touching agent
id, the other kinds when their condition becomes true (again) after having been false.

Definitions (constants in ``config/rules.yaml``, section ``infractions``):

- ``collision_vehicle`` / ``collision_pedestrian``: the ego's oriented box overlaps (or touches)
  an agent's box (vehicles: both boxes less ``vehicle_contact_tolerance_m`` on every side, so a
  corner grazing a few cm, where SUMO's own driver waits at a merge, is no collision), separating-axis test over the 4 box axes, vectorised over all agents after a
  bounding-circle pre-filter. Agents near a grade crossing (bridge) that cross the ego's heading
  at more than 30 deg are on the other level and ignored (``RoadIndex.grade_separated``).
  A pedestrian is a disc, its diameter its length or width and at least
  ``pedestrian_min_size_m`` (:func:`discs_touch_box`). A pedestrian whose centre is
  neither on a crossing nor on a normal vehicle lane (sidewalk, walking area, junction corner;
  ``RoadIndex.pedestrian_exposed``) is hit only by the ego box shrunk by
  ``pedestrian_kerb_inset_m`` on every side (the kerb overhang ``collision_layout`` tolerates
  too): SUMO places people waiting on a walking area along paths that cut across the corner
  of tight turning lanes and into the ends of crossings, and a turning car's side sweeps over
  them there without any contact in SUMO. When the world passes ``pedestrian_lanes`` (SUMO's
  lane of each person), a person on a walking area or sidewalk lane is at the kerb whatever
  its position, one on a crossing or vehicle lane is exposed, and one SUMO reports beyond its
  walking area is judged on it (:func:`onto_walking_area`).
- ``collision_layout``: one of the ego box's 4 corners, each moved ``layout_corner_inset_m`` into
  the box, is off the drivable area (vehicle lanes + junctions; sidewalks are not road). With
  ``layout_check: centre`` only the box centre is tested.
- ``red_light``: the ego enters a signalised via-lane while its link state is ``r``, ``R`` or ``u``.
  Yellow (``y``/``Y``) is not a violation (CARLA and most traffic codes allow clearing on amber).
  Two detectors, deduplicated per approach lane within ``rejudge_time_s``: (b) the ego front
  (route arc length + length/2) passes a route stop line (``route.light_events``) by more than
  ``stop_line_tolerance_m`` while the ego is on the route: the route's link is judged (works when libsumo's lane mapping hops or
  ``ego_lane`` is ''); (a) otherwise, SUMO's lane of the ego (``ego_lane``) changes from a normal
  lane to a signalised via-lane: since SUMO may map a moved ego to any via-lane leaving that lane,
  it is a violation only if every signalised link from that approach lane is red.
- ``stop_sign``: the same entering test for via-lanes of ``allway_stop`` (state ``w``) and
  ``priority_stop`` (state ``s``) links, and for signalised links showing a turn on red (``s``
  at a ``traffic_light_right_on_red`` junction: stop, then go), violated unless the ego had speed < ``stop_speed_mps``
  within the last ``stop_approach_m`` metres driven (:attr:`distance_since_stop`).
- ``route_deviation``: ``projection.deviation`` >= ``route_deviation_m`` (3.5 m): the distance
  to the route centre line, measured outside the band of same-direction lanes of the route's
  edge (on one-lane roads exactly the distance to the centre line; see route.py).
- ``wrong_way``: on a normal vehicle lane (``ego_lane``, or the lane containing the ego when
  ``ego_lane`` is ''), |ego yaw - lane tangent| > ``wrong_way_angle_deg`` for at least
  ``wrong_way_time_s``. Junction internal lanes are skipped (they overlap and curve).
- ``blocked``: speed < ``stop_speed_mps`` for ``blocked_time_s`` counted only while
  ``v_assigned > blocked_assigned_min_mps`` (the world gives no reason to wait: no red light,
  stop line or obstacle within the v_assigned ramps), or for ``blocked_absolute_time_s`` in any
  case (gridlock). Both timers restart when the ego moves.

Counters for the metrics (``monitor.counters``, per route): ``lights_met`` (signalised stop lines
the ego crossed), ``lights_passed`` (crossed without violation), ``stop_signs_met``,
``stop_signs_passed``, ``vehicle_halts`` (the ego came to a halt with a vehicle in the route
corridor within ``vehicle_halt_gap_m`` ahead).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gp3_ros.core.state import AgentArray, EgoState
from gp3_ros.rules.assigned_speed import corridor_gaps
from gp3_ros.rules.road_index import RED_STATES, STOP_ON_RED_STATE, RoadIndex
from gp3_ros.rules.route import MissionRoute, RouteProjection

INFRACTION_KINDS = ("collision_vehicle", "collision_pedestrian", "collision_layout", "red_light",
                    "stop_sign", "route_deviation", "wrong_way", "blocked")
COLLISION_KINDS = ("collision_vehicle", "collision_pedestrian", "collision_layout")
_MAX_EVENT_STEP_M = 10.0  # larger jumps of the projected arc length are not "crossings"


@dataclass
class Infraction:
    kind: str  # one of INFRACTION_KINDS
    time: float  # simulation time, s
    x: float  # ego box centre at detection, world frame
    y: float
    detail: str = ""

    def to_dict(self) -> dict:
        return {"kind": self.kind, "time": self.time, "x": self.x, "y": self.y,
                "detail": self.detail}


@dataclass
class StepInput:
    time: float  # simulation time, s
    ego: EgoState
    ego_lane: str  # libsumo vehicle.getLaneID of the ego, '' if none / unknown
    vehicles: AgentArray
    pedestrians: AgentArray
    tls_states: dict  # {tls_id: getRedYellowGreenState string}
    projection: RouteProjection  # the ego centre on the mission route
    v_assigned: float
    # Optional: SUMO lane id of each pedestrian (person.getLaneID), '' where unknown: a list
    # aligned with ``pedestrians``, or a callable(i) -> lane id (asked only for the few people
    # touching the ego). A person on a walking area or sidewalk lane is at the kerb whatever its
    # 2-D position says.
    pedestrian_lanes: object = None
    # Optional, for vehicles: callable(i) -> (SUMO lane id, position along it), asked only for
    # the few within reach of the ego: a vehicle wholly on a normal lane is judged as SUMO holds
    # it there, a box along the lane's centre line from its front, not turned by SUMO's angle.
    vehicle_lanes: object = None


def boxes_overlap(c: np.ndarray, yaw: float, length: float, width: float, centres: np.ndarray,
                  yaws: np.ndarray, lengths: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """bool (N,): does box (c, yaw, length, width) overlap or touch each of N boxes (SAT)?"""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    if len(centres) == 0:
        return np.zeros(0, bool)
    d = centres - np.asarray(c, dtype=np.float64).reshape(1, 2)
    ca, sa = np.cos(yaw), np.sin(yaw)
    cb, sb = np.cos(yaws), np.sin(yaws)
    hl1, hw1 = length / 2.0, width / 2.0
    hl2, hw2 = np.asarray(lengths) / 2.0, np.asarray(widths) / 2.0
    # Relative rotation: |u1.u2| = |cos(db)|, |u1.v2| = |sin(db)|, etc.
    ac = np.abs(ca * cb + sa * sb)  # |cos(yaw2 - yaw1)|
    as_ = np.abs(ca * sb - sa * cb)  # |sin(yaw2 - yaw1)|
    # Axis u1 (ego forward) and v1 (ego left).
    du1 = np.abs(d[:, 0] * ca + d[:, 1] * sa)
    dv1 = np.abs(-d[:, 0] * sa + d[:, 1] * ca)
    sep = du1 > hl1 + hl2 * ac + hw2 * as_
    sep |= dv1 > hw1 + hl2 * as_ + hw2 * ac
    # Axis u2 and v2 (agent's forward / left).
    du2 = np.abs(d[:, 0] * cb + d[:, 1] * sb)
    dv2 = np.abs(-d[:, 0] * sb + d[:, 1] * cb)
    sep |= du2 > hl2 + hl1 * ac + hw1 * as_
    sep |= dv2 > hw2 + hl1 * as_ + hw1 * ac
    return ~sep


def discs_touch_box(c: np.ndarray, yaw: float, length: float, width: float,
                    centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """bool (N,): does box (c, yaw, length, width) overlap or touch each of N discs? A person is
    a disc: a standing person's heading (SUMO's angle of where it last walked) says nothing
    about where its body is, and a box turned with it reaches 41 % further at 45 degrees."""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    d = centres - np.asarray(c, dtype=np.float64).reshape(1, 2)
    ca, sa = np.cos(yaw), np.sin(yaw)
    out_lon = np.maximum(np.abs(d[:, 0] * ca + d[:, 1] * sa) - length / 2.0, 0.0)
    out_lat = np.maximum(np.abs(-d[:, 0] * sa + d[:, 1] * ca) - width / 2.0, 0.0)
    return out_lon ** 2 + out_lat ** 2 <= np.asarray(radii, dtype=np.float64) ** 2


def onto_walking_area(xy: np.ndarray, outline: np.ndarray, max_shift: float = np.inf
                      ) -> np.ndarray:
    """``xy`` (2,) if it lies inside the walking area ``outline`` (its SUMO lane shape, a
    polygon, even-odd), else the nearest point of the outline if that is within ``max_shift``
    (else ``xy``: a position that far off is not the walking area's). SUMO walks a person
    across a walking area on a path with a lateral offset up to half the area's lane width
    (``max_shift``; 4 m wide), which at a corner where the area narrows puts the position it
    reports beyond the kerb, in the turning lane (town03 junction 348: 0.67 m past it, where the
    right-turning cars pass); the person is on the walking area all the same, and SUMO's drivers
    drive as if it were."""
    p = np.asarray(xy, dtype=np.float64).reshape(2)
    poly = np.asarray(outline, dtype=np.float64).reshape(-1, 2)
    if len(poly) < 3:
        return p
    a, b = poly, np.roll(poly, -1, axis=0)
    crosses = ((a[:, 1] > p[1]) != (b[:, 1] > p[1])) & (
        p[0] < a[:, 0] + (p[1] - a[:, 1]) * (b[:, 0] - a[:, 0])
        / np.where(b[:, 1] != a[:, 1], b[:, 1] - a[:, 1], 1.0))
    if np.count_nonzero(crosses) % 2 == 1:
        return p
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                               1e-12), 0.0, 1.0)
    q = a + t[:, None] * ab
    dist = np.hypot(*(q - p).T)
    k = int(np.argmin(dist))
    return q[k] if dist[k] <= max_shift else p


def pedestrians_hit(c: np.ndarray, yaw: float, length: float, width: float,
                    centres: np.ndarray, radii: np.ndarray, at_kerb: np.ndarray,
                    kerb_inset: float) -> np.ndarray:
    """bool (N,): which of N pedestrian discs a vehicle box hits: the box itself for one on a
    crossing or a vehicle lane, the box less ``kerb_inset`` on every side for one at the kerb
    (``at_kerb``). The ego's collision rule, and the test studies/pedestrian_cover.py applies
    to SUMO's own drivers."""
    hit = discs_touch_box(c, yaw, length, width, centres, radii)
    kerb = hit & np.asarray(at_kerb, bool)
    if kerb.any() and kerb_inset > 0:
        hit[kerb] = discs_touch_box(c, yaw, max(length - 2 * kerb_inset, 0.0),
                                    max(width - 2 * kerb_inset, 0.0),
                                    np.asarray(centres).reshape(-1, 2)[kerb],
                                    np.asarray(radii)[kerb])
    return hit


def ego_corners(ego: EgoState, inset: float = 0.0) -> np.ndarray:
    """(4, 2) corners of the ego box, each moved ``inset`` into the box along both axes."""
    hl = max(ego.length / 2.0 - inset, 0.0)
    hw = max(ego.width / 2.0 - inset, 0.0)
    c, s = math.cos(ego.yaw), math.sin(ego.yaw)
    fx, fy, lx, ly = hl * c, hl * s, -hw * s, hw * c
    x, y = ego.x, ego.y
    return np.array([[x + fx + lx, y + fy + ly], [x + fx - lx, y + fy - ly],
                     [x - fx - lx, y - fy - ly], [x - fx + lx, y - fy + ly]])


def _wrap(a: float) -> float:
    return float((a + np.pi) % (2 * np.pi) - np.pi)


class InfractionMonitor:
    """Stateful per-episode infraction detector (definitions in the module doc)."""

    def __init__(self, index: RoadIndex, config):
        self.index = index
        self.config = config
        self.cfg = config.infractions
        self.route: MissionRoute | None = None
        self.reset(None)

    def reset(self, route: MissionRoute | None) -> None:
        """Start a new route: clears timers, memories and the per-route counters."""
        self.route = route
        self.counters = {"lights_met": 0, "lights_passed": 0, "stop_signs_met": 0,
                         "stop_signs_passed": 0, "vehicle_halts": 0}
        self.distance_since_stop = float("inf")
        self.halt_time = 0.0
        self.relevant_halt_time = 0.0
        self.wrong_way_time = 0.0
        self._prev_time: float | None = None
        self._prev_xy: np.ndarray | None = None
        self._prev_lane = ""
        self._prev_s_front: float | None = None
        self._halted = True  # standing at the start is not a halt onset
        self._judged: dict[str, float] = {}  # approach lane -> time judged
        self._route_approaches = set() if route is None else {
            self.index.via_from.get(e.via, "") for e in route.light_events + route.stop_events}
        self._touching: dict[str, set] = {"collision_vehicle": set(), "collision_pedestrian": set()}
        self._active: set[str] = set()  # kinds whose condition held at the previous step

    # -------------------------------------------------------------------------- helpers
    def _onset(self, kind: str, cond: bool, out: list, inp: StepInput, detail: str) -> None:
        if cond and kind not in self._active:
            out.append(Infraction(kind, inp.time, inp.ego.x, inp.ego.y, detail))
        if cond:
            self._active.add(kind)
        else:
            self._active.discard(kind)

    def _collisions(self, kind: str, agents: AgentArray, inp: StepInput, min_size: float,
                    out: list) -> None:
        if len(agents) == 0:
            self._touching[kind] = set()
            return
        ego = inp.ego
        length = np.maximum(agents.length, min_size)
        width = np.maximum(agents.width, min_size)
        if kind == "collision_vehicle" and self.cfg.vehicle_contact_tolerance_m > 0:
            tol = self.cfg.vehicle_contact_tolerance_m
            length = np.maximum(length - 2 * tol, 0.0)
            width = np.maximum(width - 2 * tol, 0.0)
            ego = dataclasses.replace(ego, length=max(ego.length - 2 * tol, 0.0),
                                      width=max(ego.width - 2 * tol, 0.0))
        r_ego = 0.5 * np.hypot(ego.length, ego.width)
        reach = r_ego + 0.5 * np.hypot(length, width)
        if kind == "collision_vehicle" and inp.vehicle_lanes is not None:
            reach = reach + 0.5 * length  # its box along its lane pivots about its front
        d = np.hypot(agents.xy[:, 0] - ego.x, agents.xy[:, 1] - ego.y)
        near = np.flatnonzero(d <= reach)
        if len(near) and len(self.index.grade_crossings):
            near = near[~self.index.grade_separated(agents.xy[near], agents.yaw[near], ego.yaw)]
        hits: set = set()
        if len(near) and kind == "collision_pedestrian":
            radii = 0.5 * np.maximum(length, width)
            near = near[discs_touch_box(ego.xy, ego.yaw, ego.length, ego.width, agents.xy[near],
                                        radii[near])]
        if len(near) and kind == "collision_pedestrian":
            # Off crossings and lanes only the ego box less the tolerated kerb overhang counts;
            # SUMO's lane is asked only of the people the full box touches. A person SUMO has on
            # a walking area is judged where it is on that area (:func:`onto_walking_area`).
            xy = agents.xy[near].copy()
            at_kerb = ~self.index.pedestrian_exposed(xy)
            lanes = inp.pedestrian_lanes
            if lanes is not None and (callable(lanes) or len(lanes) == len(agents)):
                get = lanes if callable(lanes) else lanes.__getitem__
                for j, a in enumerate(near):
                    li = self.index.lanes.get(get(int(a)) or "")
                    if li is not None:
                        at_kerb[j] = not (li.function == "crossing" or li.vehicle)
                        if li.function == "walkingarea":
                            xy[j] = onto_walking_area(xy[j], li.shape, 0.5 * li.width)
            near = near[pedestrians_hit(ego.xy, ego.yaw, ego.length, ego.width, xy,
                                        radii[near], at_kerb, self.cfg.pedestrian_kerb_inset_m)]
        elif len(near) and kind == "collision_vehicle":
            xy, yaw = agents.xy[near], agents.yaw[near]
            if inp.vehicle_lanes is not None:
                xy, yaw = self._along_lanes(near, agents, inp.vehicle_lanes)
            near = near[boxes_overlap(ego.xy, ego.yaw, ego.length, ego.width, xy, yaw,
                                      length[near], width[near])]
        if len(near):
            hits = set(int(i) for i in agents.ids[near])
        for aid in sorted(hits - self._touching[kind]):
            out.append(Infraction(kind, inp.time, ego.x, ego.y, f"agent {aid}"))
        self._touching[kind] = hits

    def _along_lanes(self, near: np.ndarray, agents: AgentArray, lanes
                     ) -> tuple[np.ndarray, np.ndarray]:
        """(centres, yaws) of the vehicles ``near`` the ego, those SUMO has on a normal lane
        as boxes along that lane from their fronts. SUMO holds a vehicle on a normal lane as its
        extent along the lane at a lateral offset, and its sublane model slides a stopped car
        sideways into the next lane, its angle turning with the slide (RiLSA 2: 34 degrees at
        rest, the box pivoted about its front into the ego's lane, no contact in SUMO).
        A vehicle inside a junction, or whose rear is still on the lane before (its position
        along the lane less than its length), keeps SUMO's angle: its body follows the curve."""
        get = lanes if callable(lanes) else lanes.__getitem__
        xy, yaw = agents.xy[near].copy(), agents.yaw[near].copy()
        for j, a in enumerate(near):
            lane, pos = get(int(a)) or ("", 0.0)
            li = self.index.lanes.get(lane)
            if li is None or li.internal or not li.vehicle or pos < float(agents.length[a]):
                continue  # inside a junction, or its rear still on the lane before
            half = 0.5 * float(agents.length[a])
            front = xy[j] + half * np.array([np.cos(yaw[j]), np.sin(yaw[j])])
            along = self.index.lane_tangent(li.id, front)
            if np.isfinite(along):
                yaw[j] = along
                xy[j] = front - half * np.array([np.cos(along), np.sin(along)])
        return xy, yaw

    def _judge(self, via: str, inp: StepInput, how: str, any_link: bool = False
               ) -> Infraction | None:
        """Judge the ego entering the junction through ``via`` (signal or stop sign), once per
        approach lane within the rejudge window. ``any_link``: the ego's link is not known for
        sure (SUMO's lane mapping of a moved ego may pick any via-lane leaving the approach
        lane), so a red light counts only if every signalised link from that lane is red."""
        approach = self.index.via_from.get(via, via)
        last = self._judged.get(approach)
        if last is not None and inp.time - last < self.cfg.rejudge_time_s:
            return None
        self._judged[approach] = inp.time
        ego = inp.ego
        if via in self.index.via_tls:
            links = self.index.vias_of_lane.get(approach, [via]) if any_link else [via]
            chars = []
            for v in links:
                tls, link = self.index.via_tls[v]
                state = inp.tls_states.get(tls, "")
                chars.append(state[link] if link < len(state) else "?")
            tls, link = self.index.via_tls[via]
            ch = chars[links.index(via)] if via in links else chars[0]
            if ch == STOP_ON_RED_STATE:  # a turn on red: a stop line, judged as a stop sign
                return self._judge_stop(via, inp, f"turn on red at tls {tls} link {link}, {how}")
            self.counters["lights_met"] += 1
            if all(c in RED_STATES for c in chars):
                return Infraction("red_light", inp.time, ego.x, ego.y,
                                  f"entered {via} (tls {tls} link {link}) on '{ch}' ({how})")
            self.counters["lights_passed"] += 1
        if via in self.index.via_stop:
            return self._judge_stop(via, inp, how)
        return None

    def _judge_stop(self, via: str, inp: StepInput, how: str) -> Infraction | None:
        """A stop line (a stop sign, or a light showing a turn on red): entered without having
        stopped within ``stop_approach_m`` is ``stop_sign``."""
        self.counters["stop_signs_met"] += 1
        if self.distance_since_stop > self.cfg.stop_approach_m:
            dss = self.distance_since_stop
            return Infraction("stop_sign", inp.time, inp.ego.x, inp.ego.y,
                              f"entered {via} without stopping (last stop "
                              f"{'never' if not np.isfinite(dss) else f'{dss:.1f} m'} "
                              f"before, {how})")
        self.counters["stop_signs_passed"] += 1
        return None

    # -------------------------------------------------------------------------- step
    def step(self, inp: StepInput) -> list[Infraction]:
        """Check one step; returns the infractions that start at this step."""
        cfg, ego, index = self.cfg, inp.ego, self.index
        out: list[Infraction] = []
        dt = 0.0 if self._prev_time is None else max(inp.time - self._prev_time, 0.0)
        xy = ego.xy
        if self._prev_xy is not None and np.isfinite(self.distance_since_stop):
            self.distance_since_stop += float(np.hypot(*(xy - self._prev_xy)))
        stopped = abs(ego.speed) < cfg.stop_speed_mps
        if stopped:
            self.distance_since_stop = 0.0

        # Collisions.
        self._collisions("collision_vehicle", inp.vehicles, inp, 0.0, out)
        self._collisions("collision_pedestrian", inp.pedestrians, inp, cfg.pedestrian_min_size_m,
                         out)

        # Layout.
        pts = ego_corners(ego, cfg.layout_corner_inset_m) if cfg.layout_check == "corners" \
            else xy[None]
        off = ~index.on_drivable(pts)
        self._onset("collision_layout", bool(off.any()), out, inp,
                    f"{int(off.sum())} of {len(pts)} box points off the road")

        # Lights and stop signs, (a) by SUMO lane transition; approaches on the route are left
        # to (b) while the ego is on route (it knows the link the ego takes).
        lane = inp.ego_lane or ""
        prev = self._prev_lane
        proj = inp.projection
        route = self.route
        if lane != prev and lane and prev and index.is_vehicle_lane(prev) and \
                not index.is_internal(prev) and (lane in index.via_tls or lane in index.via_stop):
            on_route = route is not None and proj.deviation < cfg.route_deviation_m
            if not (on_route and prev in self._route_approaches):
                inf = self._judge(lane, inp, "lane change", any_link=True)
                if inf is not None:
                    out.append(inf)
        # (b) by the ego front crossing a route stop line.
        s_front = proj.s + ego.length / 2.0
        if route is not None and self._prev_s_front is not None and \
                proj.deviation < cfg.route_deviation_m and \
                0.0 < s_front - self._prev_s_front < _MAX_EVENT_STEP_M:
            tol = cfg.stop_line_tolerance_m
            for ev in route.light_events + route.stop_events:
                if self._prev_s_front < ev.s + tol <= s_front:
                    inf = self._judge(ev.via, inp, "route stop line")
                    if inf is not None:
                        out.append(inf)
        self._prev_s_front = s_front if route is not None else None

        # Route deviation.
        self._onset("route_deviation", proj.deviation >= cfg.route_deviation_m, out, inp,
                    f"{proj.deviation:.2f} m outside the route lanes")

        # Wrong way.
        wl, tangent = "", float("nan")
        if lane and index.is_vehicle_lane(lane):
            if not index.is_internal(lane):
                wl = lane
                j = min(proj.index + 1, len(route.lane_ids) - 1) if route is not None else -1
                if j >= 0 and route.lane_ids[j] == lane and proj.distance < 1.0:
                    tangent = proj.heading  # on the route's own lane: same tangent, no lookup
                else:
                    tangent = index.lane_tangent(lane, xy)
        elif not lane:
            cand, dist, tan = index.nearest_lane(xy, None)
            if cand and not index.is_internal(cand) and dist <= index.lanes[cand].width / 2:
                wl, tangent = cand, tan
        diff = abs(_wrap(ego.yaw - tangent)) if wl else 0.0
        if wl and np.degrees(diff) > cfg.wrong_way_angle_deg:
            self.wrong_way_time += dt
        else:
            self.wrong_way_time = 0.0
        self._onset("wrong_way", bool(wl) and np.degrees(diff) > cfg.wrong_way_angle_deg and
                    self.wrong_way_time >= cfg.wrong_way_time_s - 1e-9, out, inp,
                    f"heading {np.degrees(diff):.0f} deg off lane {wl}")

        # Halts, vehicle halts and blocked.
        if stopped:
            self.halt_time += dt
            if inp.v_assigned > cfg.blocked_assigned_min_mps:
                self.relevant_halt_time += dt
            half = self.config.assigned_speed.corridor_half_width_m
            if not self._halted and route is not None and len(corridor_gaps(
                    route, proj, ego, inp.vehicles, half, cfg.vehicle_halt_gap_m, index)):
                self.counters["vehicle_halts"] += 1
        else:
            self.halt_time = 0.0
            self.relevant_halt_time = 0.0
        self._halted = stopped
        blocked = (self.relevant_halt_time >= cfg.blocked_time_s - 1e-9 or
                   self.halt_time >= cfg.blocked_absolute_time_s - 1e-9)
        self._onset("blocked", blocked, out, inp,
                    f"halted {self.halt_time:.1f} s ({self.relevant_halt_time:.1f} s without "
                    f"a reason to wait)")

        self._prev_time = inp.time
        self._prev_xy = xy
        self._prev_lane = lane
        return out
