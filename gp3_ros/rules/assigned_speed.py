"""v_assigned: the desired speed the reward's r_vel compares the ego's speed to.

    v_lim   = min(speed_limit(route point at the ego), v_max)
    v_turn  = min over route points p ahead within horizon of sqrt(min(limit_p, v_max)^2 + 2 a d_p)
              (a = comfort_decel_mps2, d_p = arc length from the ego front to p): slow down
              *before* a lower limit (SUMO gives turning internal lanes lower limits); computed
              once per route as an envelope over its points, looked up per step
    v_h     = v_lim * clip((d_h - d_stop_h) / (d_slow_h - d_stop_h), 0, 1)   for each hazard h
    v_assigned = min(v_lim, v_turn, min_h v_h)

(the Roach-style linear ramp). Hazards, all taken along the route ahead of the ego, d_h = free
distance from the ego's front bumper (route arc length s_ego + length/2); the parameters and the
measured effect are in docs/reward_and_infractions.md:

- vehicle: box ahead of the ego centre along the route whose extent across the route (taken at
  its angle to the route: a turning or merging car counts when its end reaches in) comes within
  ``corridor_half_width_m`` of the route centre line; d = its rear along the route - s_front.
- box (junction blocking): the ego must not enter a junction with foe links while a slow vehicle
  ahead leaves less than its length + ``yield_box_room_m`` after it; d = stop line - s_front.
- yield: a vehicle on a conflicting link of the next junction would reach the conflict area
  while the ego crosses it (:mod:`gp3_ros.rules.junction_conflicts`); d = stop line - s_front
  (or, once past the line, to the conflict area).
- pedestrian: ahead of the front bumper (people beside or behind the ego do not count), on the
  carriageway or a crossing within ``pedestrian_corridor_half_width_m`` of the route, or at the
  kerb (sidewalk, walking area: ``RoadIndex.pedestrian_exposed`` is false) only within
  ``pedestrian_kerb_half_width_m`` (the ego's own width); where they are now and where they will
  be after ``pedestrian_predict_s`` at their velocity. One at the front bumper gives d = 0.
- merge: a lane change of the route (:func:`lane_changes`: the route blends from one lane of an
  edge to its neighbour over the middle half of the edge) is started only with a gap on the
  lane changed into: no vehicle beside the ego there, and every follower behind it at least
  ``merge_min_gap_m + v_f merge_time_gap_s + max(v_f^2 - v_ego^2, 0) / (2
  merge_follower_decel_mps2)`` behind the ego's rear (SUMO's drivers cannot see that the ego is
  about to change lanes, so a faster one closing from behind would run into it); d = the point
  where the ego's side would reach into that lane - s_front, with the yield ramp; once the ego
  front is ``merge_commit_m`` past it (or cannot stop before it at ``yield_ego_decel_mps2``)
  the ego completes the change.
- light: a route stop line (``route.light_events``) whose current colour is red (or yellow, with
  ``yellow_is_hazard``), not yet passed by the ego front; d = s_line - s_front.
- stop sign: a route stop-sign line (or a light line showing a turn on red, ``s``) not yet
  passed and not yet obeyed; it counts as obeyed when
  ``distance_since_stop + d <= infractions.stop_approach_m`` (the ego stopped within the approach
  distance of the line: the same rule the infraction monitor applies), ``distance_since_stop``
  being :attr:`InfractionMonitor.distance_since_stop`.

Agents on the other level of a grade crossing (``RoadIndex.grade_separated``: near a bridge
point, crossing the route heading at more than 30 deg) are no hazard. Every hazard is a
function of the current state only (the DAgger expert's labels depend on it).

Vectorised: agents are pre-filtered by Euclidean distance, then projected on the route window
ahead in one numpy broadcast.
"""

from __future__ import annotations

import numpy as np

from gp3_ros.core.state import LIGHT_RED, LIGHT_YELLOW, AgentArray, EgoState
from gp3_ros.rules.junction_conflicts import (JunctionConflicts, box_blocked, route_passages,
                                              yield_hazard)
from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import MissionRoute, RouteProjection

_X, _Y = np.array([1.0, 0.0]), np.array([0.0, 1.0])


def _turn_envelope(route: MissionRoute, horizon: float, decel: float, v_max: float):
    """Per route point i: min over points j ahead within ``horizon`` of
    sqrt(min(limit_j, v_max)^2 + 2 decel (s_j - s_i)) and that distance; cached on the route."""
    return route.derived(("turn_envelope", horizon, decel, v_max),
                         lambda: _compute_turn_envelope(route, horizon, decel, v_max))


def _compute_turn_envelope(route: MissionRoute, horizon: float, decel: float, v_max: float):
    s, lim = route.s, np.minimum(route.speed_limit, v_max)
    n = len(s)
    env = lim.copy()
    env_d = np.zeros(n)
    k = 1
    while k < n:
        d = s[k:] - s[:-k]
        ok = d <= horizon
        if not ok.any():
            break
        v = np.where(ok, np.sqrt(lim[k:] ** 2 + 2.0 * decel * d), np.inf)
        better = v < env[:-k]
        env[:-k][better] = v[better]
        env_d[:-k][better] = d[better]
        k += 1
    return env, env_d


def corridor_gaps(route: MissionRoute, proj: RouteProjection, ego: EgoState, agents: AgentArray,
                  half_width: float, horizon: float, index: RoadIndex | None = None
                  ) -> np.ndarray:
    """Free distances (front bumper to agent rear) of the agents in the route corridor ahead.

    With ``index``, agents on the other level of a grade crossing are left out."""
    return _corridor_gaps_multi(route, proj, ego, [(agents, half_width, horizon)], index)[0]


class _Samples:
    """Points standing in for agents in the corridor test (e.g. pedestrians now and predicted):
    the AgentArray fields the test reads, plus ``rows`` (the agent of each point)."""

    __slots__ = ("xy", "yaw", "length", "width", "rows", "n_now")

    def __init__(self, xy, yaw, length, width):
        self.xy, self.yaw, self.length, self.width = xy, yaw, length, width

    def __len__(self) -> int:
        return len(self.xy)


def _corridor_gaps_multi(route: MissionRoute, proj: RouteProjection, ego: EgoState, groups,
                         index: RoadIndex | None = None, with_rows: bool = False):
    """corridor_gaps for several (agents, half_width, horizon[, oriented]) groups in one pass
    (numpy call overhead dominates at these sizes, so all groups are culled and projected
    together). ``oriented``: the agents' boxes are taken at their angle to the route (their
    extent across and along it), not as aligned with it.
    ``with_rows``: per group ``(gaps, rows, dist)``, ``rows`` the agents' indices in their
    array, ``dist`` their distances to the route centre line."""
    groups = [g for g in groups]
    out = [np.zeros(0) for _ in groups]
    rows = [np.zeros(0, np.int64) for _ in groups]
    dists = [np.zeros(0) for _ in groups]
    live = [i for i, g in enumerate(groups) if len(g[0])]
    if not live:
        return list(zip(out, rows, dists)) if with_rows else out
    if len(live) == 1:
        a = groups[live[0]][0]
        xy, yaw, length, width = a.xy, a.yaw, a.length, a.width
        gid = np.full(len(a), live[0])
        row = np.arange(len(a))
    else:
        xy = np.concatenate([groups[i][0].xy for i in live])
        yaw = np.concatenate([groups[i][0].yaw for i in live])
        length = np.concatenate([groups[i][0].length for i in live])
        width = np.concatenate([groups[i][0].width for i in live])
        sizes = [len(groups[i][0]) for i in live]
        gid = np.repeat(live, sizes)
        row = np.arange(len(xy)) - np.repeat(np.cumsum([0] + sizes[:-1]), sizes)
    half = np.array([g[1] for g in groups])[gid]
    horizon = np.array([g[2] for g in groups])[gid]
    oriented = np.array([len(g) > 3 and bool(g[3]) for g in groups])
    oriented = oriented if oriented.any() else None
    reach = horizon + ego.length + 10.0
    reach_max = float(max(groups[i][2] for i in live)) + ego.length + 10.0
    lo, hi = proj.index, route.index_at(proj.s + reach_max) + 1
    win = route.xy[lo:hi + 1]
    grow = max(g[1] for g in groups) + 3.0
    bmin, bmax = win.min(axis=0) - grow, win.max(axis=0) + grow
    dx = xy[:, 0] - ego.x
    dy = xy[:, 1] - ego.y
    # Near, not behind the ego along the route direction, inside the window's bounding box.
    keep = ((dx * dx + dy * dy < reach * reach) &
            (dx * np.cos(proj.heading) + dy * np.sin(proj.heading) > -ego.length) &
            (xy[:, 0] >= bmin[0]) & (xy[:, 0] <= bmax[0]) &
            (xy[:, 1] >= bmin[1]) & (xy[:, 1] <= bmax[1]))
    k = np.flatnonzero(keep)
    if len(k) == 0:
        return list(zip(out, rows, dists)) if with_rows else out
    s, _, seg, dist = route.project_many(xy[k], lo, hi)
    half_w = np.maximum(width[k], 0.0) / 2.0
    half_l = np.maximum(length[k], 0.0) / 2.0
    if oriented is not None:
        # Boxes at an angle to the route reach further across it and less far along it.
        o = oriented[gid[k]]
        if o.any():
            rel = yaw[k] - route._seg_yaw[seg]
            cs, sn = np.abs(np.cos(rel)), np.abs(np.sin(rel))
            half_w, half_l = (np.where(o, half_l * sn + half_w * cs, half_w),
                              np.where(o, half_l * cs + half_w * sn, half_l))
    ok = (s > proj.s) & (dist < half[k] + half_w)
    if index is not None and len(index.grade_crossings):
        ok &= ~index.grade_separated(xy[k], yaw[k], route._seg_yaw[seg])
    gap = s - half_l - (proj.s + ego.length / 2.0)
    ok &= gap < horizon[k]
    g_ok = gid[k][ok]
    gap = gap[ok]
    r_ok = row[k][ok]
    d_ok = dist[ok]
    for i in live:
        sel = g_ok == i
        out[i] = gap[sel]
        rows[i] = r_ok[sel]
        dists[i] = d_ok[sel]
    return list(zip(out, rows, dists)) if with_rows else out


def _now_and_ahead(pedestrians: AgentArray, horizon_s: float, ego: EgoState, reach: float
                   ) -> _Samples:
    """The pedestrians within ``reach`` of the ego now, followed by the walking ones among them
    moved ``horizon_s`` ahead at their current velocity (stepping onto a crossing, into the
    road); ``rows`` maps every sample to its pedestrian, ``n_now`` counts the first part."""
    xy = pedestrians.xy
    dx, dy = xy[:, 0] - ego.x, xy[:, 1] - ego.y
    near = np.flatnonzero(dx * dx + dy * dy < reach * reach)
    moving = near[pedestrians.speed[near] > 0.2]
    step = horizon_s * pedestrians.speed[moving]
    yaw = pedestrians.yaw[moving]
    ahead = xy[moving] + (step * np.cos(yaw))[:, None] * _X + (step * np.sin(yaw))[:, None] * _Y
    rows = np.concatenate([near, moving])
    out = _Samples(np.concatenate([xy[near], ahead]), pedestrians.yaw[rows],
                   pedestrians.length[rows], pedestrians.width[rows])
    out.rows, out.n_now = rows, len(near)
    return out


def _pedestrians_in_the_way(index: RoadIndex | None, samples: _Samples, found,
                            kerb_half: float, ego: EgoState) -> np.ndarray:
    """Free distances to the pedestrians that can be hit, now or ``pedestrian_predict_s``
    ahead (``samples`` from :func:`_now_and_ahead`; ``found`` their ``(gaps, rows, dist)`` in
    the wide pedestrian corridor, ``rows`` indexing the samples).

    On the carriageway or a crossing (``RoadIndex.pedestrian_exposed``) the wide corridor
    applies; people on a sidewalk or walking area are at the kerb, as the infraction monitor
    also judges them, and count only within ``kerb_half`` (plus half their width) of the route
    centre line, i.e. inside the ego's own width (a junction corner the route's turn cuts
    across). Only people ahead count: one beside or behind the ego (negative gap) is passed,
    not run into, except one now at the front bumper within the ego's width (distance 0: the
    ego does not move off into them)."""
    gaps, rows, dist = found
    if len(gaps) == 0:
        return gaps
    reach = np.maximum(samples.length[rows], 0.5)
    cand = gaps >= -reach
    if not cand.any():
        return gaps[:0]
    gaps, rows, dist, reach = gaps[cand], rows[cand], dist[cand], reach[cand]
    exposed = index.pedestrian_exposed(samples.xy[rows]) if index is not None else \
        np.ones(len(rows), bool)
    in_way = exposed | (dist < kerb_half + np.maximum(samples.width[rows], 0.0) / 2.0)
    out = gaps[in_way & (gaps >= 0.0)]
    # Now at the bumper: gap in [-(person's length), 0) and within the ego's width.
    touching = in_way & (gaps < 0.0) & (rows < samples.n_now) & (dist < ego.width / 2.0 + 0.3)
    return np.concatenate([out, np.zeros(1)]) if touching.any() else out


def assigned_speed_detail(index: RoadIndex, route: MissionRoute, projection: RouteProjection,
                          ego: EgoState, vehicles: AgentArray, pedestrians: AgentArray,
                          light_states_by_line: np.ndarray, config,
                          distance_since_stop: float = float("inf"),
                          light_stops_by_line: np.ndarray | None = None
                          ) -> tuple[float, str, float]:
    """``(v_assigned, limiting cause, its distance)``; cause in limit (speed limit or v_max),
    turn, vehicle, box, yield, merge, pedestrian, light, stop_sign. ``light_stops_by_line``
    (bool (M,), ``RoadIndex.light_stops``): light lines showing a turn on red, stop lines like a
    sign's."""
    c = config.assigned_speed
    i = min(projection.index + 1, len(route.speed_limit) - 1)
    v_lim = float(min(route.speed_limit[i], c.v_max_mps))
    best, cause, cause_d = v_lim, "limit", 0.0
    s_front = projection.s + ego.length / 2.0

    # Lower speed limits ahead (turns): comfortable deceleration profile, from the per-route
    # envelope (first point at or past the front bumper, plus the part of a metre before it).
    env, env_d = _turn_envelope(route, c.horizon_m, c.comfort_decel_mps2, c.v_max_mps)
    i = int(np.searchsorted(route.s, s_front))
    if i < len(env):
        gap = float(route.s[i]) - s_front
        v_turn = float(np.sqrt(env[i] ** 2 + 2.0 * c.comfort_decel_mps2 * gap))
        if v_turn < best:
            best, cause, cause_d = v_turn, "turn", float(env_d[i]) + gap

    def consider(kind: str, d: np.ndarray, d_stop: float, d_slow: float):
        nonlocal best, cause, cause_d
        if len(d) == 0:
            return
        dmin = float(d.min())
        v = v_lim * min(max((dmin - d_stop) / (d_slow - d_stop), 0.0), 1.0)
        if v < best:
            best, cause, cause_d = v, kind, dmin

    # Lights and stop signs first: when one of them already holds the ego at 0 (waiting at a
    # red light, much of the time in town), the agents cannot lower v_assigned further.
    if len(route.light_s):
        d = route.light_s - s_front
        states = np.asarray(light_states_by_line)[route.light_line] if len(
            light_states_by_line) else np.zeros(len(d), np.int8)
        hazard = states == LIGHT_RED
        if c.yellow_is_hazard:
            hazard |= states == LIGHT_YELLOW
        sel = hazard & (d >= 0.0) & (d < c.light_slow_m)
        consider("light", d[sel], c.light_stop_m, c.light_slow_m)
        if light_stops_by_line is not None and len(light_stops_by_line):
            # A turn on red: stop at the line, then go when clear (as at a stop sign).
            stop = np.asarray(light_stops_by_line)[route.light_line]
            sel = stop & (d >= 0.0) & (d < c.stop_sign_slow_m) & \
                ~_stop_obeyed(d, distance_since_stop, config)
            consider("stop_sign", d[sel], c.stop_sign_stop_m, c.stop_sign_slow_m)

    if len(route.stop_s):
        d = route.stop_s - s_front
        obeyed = _stop_obeyed(d, distance_since_stop, config)
        sel = (d >= 0.0) & (d < c.stop_sign_slow_m) & ~obeyed
        consider("stop_sign", d[sel], c.stop_sign_stop_m, c.stop_sign_slow_m)
    if best <= 0.0:
        return 0.0, cause, cause_d

    passages = route_passages(route, JunctionConflicts.of(index, c.yield_lookback_m)) \
        if c.yield_enabled and index is not None else None
    # Vehicles to vehicle_slow_m (beyond it the ramp is 1), or past the next junction's exit
    # when its stop line is near (the junction-blocking rule looks there).
    reach_v = c.vehicle_slow_m
    if passages:
        i = passages.next_entry(s_front)
        if i < len(passages) and passages.s_in[i] - s_front < c.yield_slow_m:
            reach_v = max(reach_v, min(passages[i][1] - s_front + ego.length
                                       + c.yield_box_room_m, c.horizon_m))
    peds = _now_and_ahead(pedestrians, c.pedestrian_predict_s, ego,
                          c.pedestrian_slow_m + ego.length + 10.0 + 4.0 * c.pedestrian_predict_s)
    (gv, rv, _), peds_found = _corridor_gaps_multi(route, projection, ego, [
        # Vehicles as oriented boxes: one turning or merging at an angle counts when its end
        # reaches into the corridor.
        (vehicles, c.corridor_half_width_m, reach_v, True),
        (peds, c.pedestrian_corridor_half_width_m, c.pedestrian_slow_m)], index,
        with_rows=True)
    consider("vehicle", gv, c.vehicle_stop_m, c.vehicle_slow_m)
    # (each stage only while v_assigned is not already 0, e.g. waiting in a queue)
    if best > 0.0 and passages:
        d = box_blocked(passages, s_front, ego.speed, ego.length, gv, vehicles.speed[rv], c,
                        c.horizon_m)
        if d is not None:
            consider("box", np.array([d]), c.yield_stop_m, c.yield_slow_m)
        if best > 0.0:
            d = yield_hazard(passages, s_front, ego.speed, ego.length, vehicles,
                             light_states_by_line, c, c.horizon_m)
            if d is not None:
                consider("yield", np.array([d]), c.yield_stop_m, c.yield_slow_m)
    if best > 0.0 and c.merge_enabled and index is not None:
        d = merge_wait(route, projection, ego, vehicles, index, c)
        if d is not None:
            consider("merge", np.array([d]), c.yield_stop_m, c.yield_slow_m)
    if best > 0.0:
        consider("pedestrian", _pedestrians_in_the_way(
            index, peds, peds_found, c.pedestrian_kerb_half_width_m, ego),
            c.pedestrian_stop_m, c.pedestrian_slow_m)
    return max(best, 0.0), cause, cause_d


class LaneChange:
    """One lane change of a route: the blend from ``from_lane`` to ``lane`` (same edge) runs
    over route arc lengths ``[s_begin, s_end]``; ``target`` is ``lane``'s centre line extended
    straight back by ``lookback`` m (a MissionRoute, for its projection); ``blend_s`` /
    ``blend_offset``: the route's points in the blend and their distance to that centre line."""

    __slots__ = ("s_begin", "s_end", "from_lane", "lane", "half_width", "target", "blend_s",
                 "blend_offset")

    def __init__(self, s_begin, s_end, from_lane, lane, half_width, target, blend_s,
                 blend_offset):
        self.s_begin, self.s_end = s_begin, s_end
        self.from_lane, self.lane, self.half_width, self.target = (from_lane, lane, half_width,
                                                                   target)
        self.blend_s, self.blend_offset = blend_s, blend_offset

    def s_enter(self, ego_width: float) -> float:
        """Route arc length where the ego's side first reaches into the lane changed into."""
        inside = np.flatnonzero(self.blend_offset < self.half_width + ego_width / 2.0)
        return float(self.blend_s[inside[0]]) if len(inside) else self.s_end


def lane_changes(route: MissionRoute, index: RoadIndex, lookback: float) -> list[LaneChange]:
    """The route's lane changes, in route order (cached on the route).

    ``build_route`` blends a lane change over the middle half of its edge and labels the blend's
    second half with the new lane, so a change is where ``lane_ids`` switches between two lanes
    of one normal edge; it begins a quarter of the lane's length before that point."""
    return route.derived(("lane_changes", float(lookback)),
                         lambda: _find_lane_changes(route, index, lookback))


def _find_lane_changes(route: MissionRoute, index: RoadIndex, lookback: float
                       ) -> list[LaneChange]:
    out = []
    ids = route.lane_ids
    for i in np.flatnonzero(ids[1:] != ids[:-1]) + 1:
        a, b = index.lanes.get(ids[i - 1]), index.lanes.get(ids[i])
        if a is None or b is None or a.internal or b.internal or a.edge != b.edge:
            continue
        quarter = 0.25 * a.length
        shape = np.asarray(b.shape, dtype=np.float64)
        head = shape[1] - shape[0]
        head = head / max(float(np.hypot(*head)), 1e-9)
        xy = np.vstack([shape[0] - lookback * head, shape])
        seg = np.hypot(*np.diff(xy, axis=0).T)
        keep = np.concatenate([[True], seg > 1e-6])
        xy = xy[keep]
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        target = MissionRoute(edges=[b.edge], lanes=[b.id], xy=xy, s=s,
                              speed_limit=np.full(len(xy), b.speed),
                              lane_ids=np.full(len(xy), b.id, dtype=object))
        s0, s1 = float(route.s[i]) - quarter, float(route.s[i]) + quarter
        blend = np.flatnonzero((route.s >= s0) & (route.s <= s1))
        offset = np.abs(target.project_many(route.xy[blend])[1])
        out.append(LaneChange(s0, s1, a.id, b.id, 0.5 * b.width, target, route.s[blend], offset))
    return out


def merge_wait(route: MissionRoute, projection: RouteProjection, ego: EgoState,
               vehicles: AgentArray, index: RoadIndex, c) -> float | None:
    """Distance from the ego front to where its side would reach into the lane of the next
    lane change (:meth:`LaneChange.s_enter`) when it must wait there (no gap on that lane), or
    None (no change near, a gap, or already committed)."""
    s_front = projection.s + ego.length / 2.0
    v_e = max(float(ego.speed), 0.0)
    for ch in lane_changes(route, index, c.merge_lookback_m):
        if s_front > ch.s_end:
            continue
        d = ch.s_enter(ego.width) - s_front
        if d < -c.merge_commit_m or d < v_e * v_e / (2.0 * c.yield_ego_decel_mps2) - \
                c.merge_commit_m:
            continue  # under way, passed, or too late to stop before it: completed
        if d > c.yield_slow_m or len(vehicles) == 0:
            return None
        dx, dy = vehicles.xy[:, 0] - ego.x, vehicles.xy[:, 1] - ego.y
        near = np.flatnonzero(dx * dx + dy * dy < (c.merge_lookback_m + ego.length + 10.0) ** 2)
        if len(near) == 0:
            return None
        t = ch.target
        s_v, lat_v, seg, _ = t.project_many(vehicles.xy[near])
        s_e = float(t.project_many(np.array([[ego.x, ego.y]]))[0][0])
        aligned = np.cos(vehicles.yaw[near] - t._seg_yaw[seg]) > 0.5
        half_len = np.maximum(vehicles.length[near], 0.0) / 2.0
        on_lane = aligned & (np.abs(lat_v) < ch.half_width)
        behind = s_v - half_len < s_e + ego.length / 2.0  # not wholly ahead of the ego front
        cand = on_lane & behind & (s_v > s_e - c.merge_lookback_m)
        if not cand.any():
            return None
        gap = (s_e - ego.length / 2.0) - (s_v[cand] + half_len[cand])  # follower front to rear
        v_f = np.maximum(vehicles.speed[near][cand], 0.0)
        need = c.merge_min_gap_m + v_f * c.merge_time_gap_s + \
            np.maximum(v_f * v_f - v_e * v_e, 0.0) / (2.0 * c.merge_follower_decel_mps2)
        return max(d, 0.0) if bool((gap < need).any()) else None
    return None


def _stop_obeyed(d: np.ndarray, distance_since_stop: float, config) -> np.ndarray:
    """The route's stop signs at front-bumper distances ``d`` the ego has obeyed: it stopped
    within ``stop_approach_m`` before the line (``distance_since_stop + d`` is the distance
    from its last stop to the line; it does not change while the ego drives on, so a sign once
    obeyed stays obeyed after the ego passed it)."""
    return distance_since_stop + d <= config.infractions.stop_approach_m


def obeyed_stop_lines(route: MissionRoute, projection: RouteProjection, ego: EgoState,
                      distance_since_stop: float, config) -> np.ndarray:
    """Rows of ``RoadIndex.stop_sign_lines`` of the route's stop signs the ego has obeyed (the
    same rule that releases v_assigned). The world marks them in ``WorldState.stop_signs``
    (state LIGHT_GREEN) and the BEV stops drawing them, as Roach's does: with every sign always
    drawn, a car standing at one cannot tell "stop" from "stopped, go" (the blocked routes of
    docs/policy.md)."""
    if not len(route.stop_s):
        return np.zeros(0, np.int64)
    d = route.stop_s - (projection.s + ego.length / 2.0)
    return route.stop_line[_stop_obeyed(d, distance_since_stop, config)]


def turn_on_red_lines(route: MissionRoute, projection: RouteProjection, ego: EgoState,
                      distance_since_stop: float, config, light_stops_by_line: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, obeyed)``: the rows of ``RoadIndex.light_lines`` showing a turn on red now
    (``light_stops_by_line``), and for each whether the ego has obeyed it as a stop line (the
    rule that releases v_assigned; only the route's own lines can be obeyed). The world draws
    the unobeyed ones as stop-sign lines over the light."""
    rows = np.flatnonzero(np.asarray(light_stops_by_line, bool))
    obeyed = np.zeros(len(rows), bool)
    if len(rows) and len(route.light_s):
        d = route.light_s - (projection.s + ego.length / 2.0)
        done = route.light_line[_stop_obeyed(d, distance_since_stop, config)]
        obeyed = np.isin(rows, done)
    return rows, obeyed


def assigned_speed(index: RoadIndex, route: MissionRoute, projection: RouteProjection,
                   ego: EgoState, vehicles: AgentArray, pedestrians: AgentArray,
                   light_states_by_line: np.ndarray, config,
                   distance_since_stop: float = float("inf"),
                   light_stops_by_line: np.ndarray | None = None) -> float:
    """v_assigned in m/s (formula in the module doc). ``config`` is a RulesConfig."""
    return assigned_speed_detail(index, route, projection, ego, vehicles, pedestrians,
                                 light_states_by_line, config, distance_since_stop,
                                 light_stops_by_line)[0]
