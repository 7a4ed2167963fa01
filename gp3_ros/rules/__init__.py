"""Traffic rules of the driving world: road index, mission routes, infractions, v_assigned, reward.

Configuration: :class:`~gp3_ros.rules.config.RulesConfig` (``config/rules.yaml``), loaded with
:func:`~gp3_ros.rules.config.load_rules_config` (``gp3_ros/rules/config.py``).
Definitions and every deviation from the paper: ``docs/reward_and_infractions.md``.

Typical use by the world, every 0.1 s step::

    index = RoadIndex.from_net(town.net_path)
    route = plan_route(index, rng, cfg.route.min_length_m)   # spawn the ego at route.xy[0]
    monitor = InfractionMonitor(index, cfg); monitor.reset(route)   # counters are per route
    proj = route.project(ego.xy, hint_index=prev.index)
    lights = index.light_states(tls_states)          # (M,) LIGHT_* per light line
    turns = index.light_stops(tls_states)            # (M,) bool: a turn on red (stop, then go)
    v_a = assigned_speed(index, route, proj, ego, vehicles, pedestrians, lights, cfg,
                         distance_since_stop=monitor.distance_since_stop,
                         light_stops_by_line=turns)
    infr = monitor.step(StepInput(t, ego, ego_lane, vehicles, pedestrians, tls_states, proj, v_a,
                                  pedestrian_lanes=lambda i: person_lane(i)))  # optional
    r, terms = compute_reward(cfg, ego, proj, v_a, cfg.assigned_speed.v_max_mps, steer,
                              prev_steer, infr)
"""

from __future__ import annotations

from gp3_ros.rules.road_index import RoadIndex, LaneInfo, light_states_from_tls
from gp3_ros.rules.route import MissionRoute, RouteProjection, RouteEvent, plan_route
from gp3_ros.rules.infractions import (
    INFRACTION_KINDS, COLLISION_KINDS, Infraction, InfractionMonitor, StepInput, boxes_overlap)
from gp3_ros.rules.assigned_speed import (assigned_speed, assigned_speed_detail,
                                          obeyed_stop_lines, turn_on_red_lines)
from gp3_ros.rules.reward import compute_reward

__all__ = [
    "RoadIndex", "LaneInfo", "light_states_from_tls", "MissionRoute",
    "RouteProjection", "RouteEvent", "plan_route", "INFRACTION_KINDS", "COLLISION_KINDS",
    "Infraction", "InfractionMonitor", "StepInput", "boxes_overlap", "assigned_speed",
    "assigned_speed_detail", "obeyed_stop_lines", "turn_on_red_lines", "compute_reward",
]
