"""DrivingWorld: SUMO background traffic + our ego + the rules, one 0.1 s step at a time.

The loop of one step (``ego_driver="policy"``)::

    action -> bicycle model (ego_dynamics) -> vehicle.moveToXY(front bumper, keepRoute=2)
           -> simulationStep -> context-subscription read of agents near the ego
           -> route projection -> assigned speed -> infraction monitor -> reward
           -> route bookkeeping (arrival: next route from here; the episode goes on)

With ``ego_driver="sumo"`` (the autopilot) SUMO's own driver moves the ego along the mission route
and the world recovers the action that our bicycle model would have needed
(:meth:`BicycleModel.invert`); everything after the move is identical, so the same infractions,
reward and metrics apply to both.

The planned route is kept here (``self.route``); SUMO's idea of the ego's route is only refreshed
(``setRoute``) when the ego enters a planned edge, because ``moveToXY(keepRoute=2)`` replaces it
whenever the ego lands on another edge.

Determinism: one episode seed fixes SUMO's ``--seed``, the demand variant (``seed %
demand_variants``) and the route RNG; the same seed gives a bit-identical trajectory.

libsumo holds one simulation per process: several DrivingWorld objects in one process share it, and
only the one reset last may step (checked). Use the vector env for parallel worlds.
"""

from __future__ import annotations

import logging
import math
from time import perf_counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gp3_ros.core.config import load_config, param, section
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, EgoState, StopLines, WorldState
from gp3_ros.world import towns
from gp3_ros.world.bounded_demand import applies as bounded_demand_applies, region_feeder
from gp3_ros.world.demand import make_demand
from gp3_ros.world.ego_dynamics import BicycleModel, EgoConfig, EgoControls, split_action
from gp3_ros.world.sumo_session import (EGO_ID, EGO_TYPE, get_session, sumo_angle_to_yaw,
                                        sumo_args, yaw_to_sumo_angle)
from gp3_ros.world.user_demand import EGO_BASE_TYPE, check_route_files, ego_base_type_file

EGO_DRIVERS = ("policy", "sumo")
_SAID: set[str] = set()  # networks whose route planning note was logged
TIMER_KEYS = ("ego", "sumo_step", "read", "rules", "bookkeeping")


@dataclass
class WorldConfig:
    step_length: float = param(0.1, "simulation step (s); the paper runs at 10 Hz", 0.01, 1.0)
    warmup_s: float = param(20.0, "background traffic runs this long before the ego appears (s)",
                            0.0, 600.0)
    max_episode_steps: int = param(5000, "truncate the episode after this many steps", 1, 10**7)
    arrival_margin_m: float = param(5.0, "a route is complete when at most this much is left (m)",
                                    0.0, 50.0)
    read_radius_m: float = param(60.0, "radius of the per-step read of agents around the ego (m)",
                                 5.0, 500.0)
    sensor_range_m: float = param(50.0, "trajectory-log range around the ego (m)", 1.0, 500.0)
    signal_read_radius_m: float = param(
        250.0, "signal programs within this distance of the ego are read every step, the others "
               "when their next switch is due (the same states: a static program changes only "
               "at its switches), m", 0.0, 1e6)
    log_stride: int = param(4, "trajectory-log sample every N steps (0.4 s)", 1, 100)
    demand_variants: int = param(4, "distinct background-demand seeds cycled by episode seed",
                                 1, 1000)
    spawn_clearance_m: float = param(12.0, "free radius around the ego's spawn point (m)", 0.0,
                                     100.0)
    spawn_offset_m: float = param(6.0, "ego centre this far along the route from its start (m)",
                                  2.5, 100.0)
    spawn_attempts: int = param(30, "routes tried per reset before giving up", 1, 1000)
    match_threshold_m: float = param(10.0, "moveToXY matchThreshold: max ego distance to a lane "
                                           "SUMO maps it on (m)", 1.0, 1000.0)
    lateral_resolution: float = param(0.8, "sublane resolution when SUMO drives the ego (m)",
                                      0.1, 5.0)
    autopilot_speed_factor: float = param(1.0, "SUMO autopilot speedFactor (x speed limit)",
                                          0.1, 2.0)
    extend_lookahead_m: float = param(60.0, "plan the next route when this much is left (m)",
                                      5.0, 1000.0)
    route_timeout_base_s: float = param(60.0, "a route times out after base + per_m x length "
                                              "seconds (CARLA-style route time limit)", 1.0, 1e6)
    route_timeout_s_per_m: float = param(0.5, "seconds allowed per metre of route (0.5: an "
                                              "average of 2 m/s)", 0.0, 100.0)
    ego: EgoConfig = section(EgoConfig, "the ego's kinematic bicycle model")

    def validate(self) -> None:
        if self.sensor_range_m > self.read_radius_m:
            raise ConfigError(f"sensor_range_m = {self.sensor_range_m} exceeds read_radius_m = "
                              f"{self.read_radius_m} (agents beyond the read radius are unseen)")


def load_world_config(path: str | Path | None = None) -> WorldConfig:
    return load_config(WorldConfig, path, "world.yaml")


@dataclass
class StepResult:
    state: WorldState
    reward: float
    terms: dict[str, float]
    infractions: list
    terminated: bool
    truncated: bool
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class RouteLog:
    """Raw per-route bookkeeping; turned into a metrics RouteRecord by :meth:`to_record`."""

    index: int  # route number within the episode
    episode_seed: int
    length_m: float
    start_time: float
    s_max: float = 0.0
    completed: bool = False
    end_time: float = 0.0
    steps: int = 0
    distance_m: float = 0.0
    infractions: list = field(default_factory=list)
    counters: dict = field(default_factory=dict)  # InfractionMonitor.counters at the route end
    ended_by: str = ""  # "arrived" | infraction kind | "timeout"

    @property
    def completion(self) -> float:
        if self.completed:
            return 1.0
        return float(np.clip(self.s_max / max(self.length_m, 1e-9), 0.0, 1.0))

    def to_record(self, town: str = ""):
        """The metrics module's :class:`gp3_ros.metrics.driving.RouteRecord` of this route."""
        # networkx (via gp3_ros.metrics): loaded on first use, not at import
        from gp3_ros.metrics.driving import RouteRecord

        c = self.counters
        return RouteRecord(route_length_m=self.length_m, distance_driven_m=self.distance_m,
                           completion=self.completion, infractions=list(self.infractions),
                           lights_met=int(c.get("lights_met", 0)),
                           lights_passed=int(c.get("lights_passed", 0)),
                           vehicle_halts=int(c.get("vehicle_halts", 0)),
                           duration_s=self.end_time - self.start_time, completed=self.completed,
                           end_reason=self.ended_by, town=town, seed=self.episode_seed)


class DrivingWorld:
    """See the module docstring. ``town``: a Town (gp3_ros.world.towns), a town name or the path
    of a SUMO ``.net.xml``. ``route_files``: the user's own SUMO demand files (``.rou.xml``),
    loaded at every reset instead of the generated background demand (``density`` is then only
    a label); checked against the network here (gp3_ros.world.user_demand)."""

    def __init__(self, config: WorldConfig | None = None, town: Any = None,
                 density: str = "regular", seed: int = 0, ego_driver: str = "policy",
                 rules_config: Any = None, route_files: Any = None) -> None:
        if ego_driver not in EGO_DRIVERS:
            raise ConfigError(f"ego_driver = {ego_driver!r} must be one of {list(EGO_DRIVERS)}")
        # networkx (via gp3_ros.rules): loaded on first use, not at import
        from gp3_ros.rules.road_index import RoadIndex

        self.cfg = config or load_world_config()
        if town is None or isinstance(town, (str, Path)):
            t = str(town) if town is not None else None
            is_net = t is not None and (t.endswith((".xml", ".xml.gz")) or Path(t).is_file())
            town = towns.resolve_town(None, t) if is_net else towns.resolve_town(t, None)
        self.town = town
        self.density = density
        self.route_files: tuple[Path, ...] = ()
        if route_files:
            self.route_files = check_route_files(route_files, town.net_path)
        self.ego_driver = ego_driver
        self._init_driver = ego_driver
        self.base_seed = int(seed)
        self.index = RoadIndex.from_net(town.net_path)
        self._say_where_routes_go()
        self.rules = _Rules(self.index, rules_config)
        #: the longest mission route drawn here: bounded on a large network only (a city's
        #: uniformly drawn destinations are 2.3-5.5 km away; no shipped town is large)
        bound = self.rules.cfg.route.large_network_max_length_m
        self.max_route_length_m = bound if bound > 0 and bounded_demand_applies(town) \
            else math.inf
        self.model = BicycleModel(self.cfg.ego, self.cfg.step_length)
        self.session = get_session()  # test hook: direct libsumo access via world.session.ts
        self.episode = -1
        self.episode_seed = self.base_seed
        self.route = None
        self.route_logs: list[RouteLog] = []  # finished routes of the current episode
        self.demand = None  # the Demand of the current episode (world.demand.report())
        self._state: WorldState | None = None
        self._state_lost = False
        self._episode_over = False
        self._continuation_error: str | None = None
        self._proj = None
        self._log: RouteLog | None = None
        self._stop_signs = StopLines(self.index.stop_sign_lines.copy(),
                                     np.full(len(self.index.stop_sign_lines), LIGHT_RED, np.int8))
        self.ego_id = -1
        self._closed = False
        #: seconds spent per part of step() since construction (gp3 bench env reads them)
        self.timers: dict[str, float] = {k: 0.0 for k in TIMER_KEYS}

    # ------------------------------------------------------------------ public API
    @property
    def state(self) -> WorldState:
        if self._state is None:
            raise RuntimeError("DrivingWorld.state before reset()")
        return self._state

    @property
    def projection(self):
        """The ego centre on the current mission route (rules RouteProjection) at the last step."""
        return self._proj

    @property
    def route_log(self) -> RouteLog:
        """Bookkeeping of the route being driven (finished ones are in ``route_logs``)."""
        return self._log

    @property
    def routes_completed(self) -> int:
        return sum(1 for r in self.route_logs if r.completed)

    def reset(self, seed: int | None = None) -> WorldState:
        """Start a new episode: fresh demand (or the user's route files) and SUMO run, warm-up, a
        mission route, the ego."""
        self.episode += 1
        self._state_lost = False
        self._episode_over = False
        self._continuation_error: str | None = None
        self.ego_driver = self._init_driver  # a hand-over lasts until the episode ends
        self.episode_seed = int(seed) if seed is not None else self.base_seed + self.episode
        s = self.episode_seed
        cfg = self.cfg
        self.rng = np.random.default_rng(s)
        extra: list[str] = []
        feeder = None
        if self.route_files:  # the user's demand (the ego's mission route is still ours)
            self.demand = None
            routes = [ego_base_type_file(), *self.route_files]
            # load the files whole: SUMO otherwise drops (with a warning we silence) every
            # element that departs before the one preceding it in a file
            extra = ["--route-steps", "0"]
        else:
            demand = make_demand(self.town, self.density, s % cfg.demand_variants)
            self.demand = demand  # achieved vs target: demand.report()
            # a large network: only the agents near the ego's routes enter SUMO (bounded_demand)
            feeder = region_feeder(self.town, demand)
            routes = feeder.route_files() if feeder else [demand.vehicle_routes,
                                                          demand.person_routes]
            extra = feeder.sumo_options() if feeder else []
        args = sumo_args(self.town.net_path, [r for r in routes if r], s, cfg.step_length,
                         cfg.lateral_resolution if self.ego_driver == "sumo" else None,
                         extra)
        ses = self.session
        try:
            ses.start(args)
        except Exception as e:  # libsumo's TraCIException / FatalTraCIError: SUMO said no
            msg = str(e).strip().splitlines()
            raise InputError(f"{self.town.name}: SUMO did not start "
                             f"({msg[0] if msg else type(e).__name__})") from None
        ses.owner = self
        ts = ses.ts
        self._first_route = None
        if not self.route_files and feeder is not None:
            # the region needs the route before the warm-up: plan it now (spawn uses it first)
            self._first_route = self._plan()
            ses.feeder = feeder
            feeder.cover(ts, [self._first_route.edges], ses.time)
        for _ in range(int(round(cfg.warmup_s / cfg.step_length))):
            ses.step()
        self._define_ego_type()
        self._spawn()
        self.ego_id = ses.ids.lookup(EGO_ID)
        ses.subscribe_context(EGO_ID, cfg.read_radius_m)
        self.steps = 0
        self.route_logs = []
        self._route_no = 0
        self._next_edges: list[str] | None = None
        self._ahead = None
        self._prev_steer = 0.0
        self._last_road = ts.vehicle.getRoadID(EGO_ID)
        self._new_route_log()
        self.rules.reset(self.route)
        state, _ = self._observe(EgoControls(0.0, 0.0, 0.0))
        self._proj = self.route.project(state.ego.xy)
        self._state = state
        return state

    def step(self, action) -> StepResult:
        """Advance 0.1 s. ``action`` = [acc, steer] (ignored, except for logging, in sumo mode)."""
        ses = self.session
        if getattr(ses, "owner", None) is not self:
            raise RuntimeError("this process's SUMO was reset by another DrivingWorld; reset() "
                               "this one again (libsumo runs one simulation per process)")
        if self._state is None:
            raise RuntimeError("DrivingWorld.step before reset()")
        if self._state_lost:
            raise RuntimeError("the ego left the simulation and the episode was truncated; "
                               "call reset()")
        if self._episode_over:
            raise RuntimeError("the episode ended (its route could not be continued); "
                               "call reset()")
        ts = ses.ts
        cfg = self.cfg
        prev = self._state.ego
        tm = self.timers
        t0 = perf_counter()
        if self.ego_driver == "policy":
            u = self.model.step(action)
            fx, fy = self.model.front_bumper
            try:
                ts.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, yaw_to_sumo_angle(self.model.yaw),
                                    keepRoute=2, matchThreshold=cfg.match_threshold_m)
            except ts.TraCIException:
                pass  # off the map: SUMO keeps its last position; our geometry flags layout
            t1 = perf_counter()
            ses.step()
            if self._ego_lost():
                return self._lost_result()
            t2 = perf_counter()
            applied = np.array([u.throttle - u.brake, u.steer])
        else:
            t1 = perf_counter()
            ses.step()
            if self._ego_lost():
                return self._lost_result()
            t2 = perf_counter()
            applied = self._follow_sumo_ego(prev)
            u = self.model.controls
        state, lane = self._observe(u)
        ego = state.ego
        self.steps += 1
        t3 = perf_counter()
        tm["ego"] += t1 - t0
        tm["sumo_step"] += t2 - t1
        tm["read"] += t3 - t2

        # Route bookkeeping and rules.
        route = self.route
        proj = route.project(ego.xy, self._proj.index)
        self._proj = proj
        if self._ahead is not None:  # hazards past the route end lie on the next route
            self._ahead_proj = self._ahead.project(ego.xy, self._ahead_proj.index)
            hazard_route, hazard_proj = self._ahead, self._ahead_proj
        else:
            hazard_route, hazard_proj = route, proj
        v_assigned = self.rules.assigned_speed(state, hazard_route, hazard_proj,
                                               self._light_stops)
        state.stop_signs = self._stop_sign_states(
            self.rules.obeyed_stop_lines(state, hazard_route, hazard_proj))
        if self._light_stops.any():
            state.stop_signs = self._with_turns_on_red(
                state.stop_signs, *self.rules.turn_on_red_lines(state, hazard_route, hazard_proj,
                                                                self._light_stops))
        infractions = self.rules.infractions(state, lane, self._tls, proj, v_assigned,
                                             self._person_lane, self._vehicle_lane)
        # progress_m (the carl reward's completion): arc length beyond the route's best so far,
        # at most the distance driven (not the spawn offset at the start, nor a projection jump)
        reward, terms = self.rules.reward(
            ego, proj, v_assigned, u.steer, self._prev_steer, infractions,
            progress_m=min(max(proj.s - self._log.s_max, 0.0),
                           math.hypot(ego.x - prev.x, ego.y - prev.y)),
            route_length_m=route.length,
            speed_limit=float(route.speed_limit[min(proj.index + 1, len(route.speed_limit) - 1)]))
        t4 = perf_counter()
        tm["rules"] += t4 - t3
        self._prev_steer = u.steer
        log = self._log
        log.steps += 1
        log.distance_m += float(math.hypot(ego.x - prev.x, ego.y - prev.y))
        log.s_max = max(log.s_max, proj.s)
        log.end_time = state.time
        log.infractions.extend(infractions)
        log.counters = dict(self.rules.monitor.counters)

        terminated = bool(infractions)
        timed_out = state.time - log.start_time > (cfg.route_timeout_base_s
                                                   + cfg.route_timeout_s_per_m * log.length_m)
        at_limit = self.steps >= cfg.max_episode_steps
        truncated = (not terminated) and (at_limit or timed_out)
        remaining = route.length - proj.s
        if not terminated and remaining <= cfg.extend_lookahead_m and self._next_edges is None:
            self._plan_next()
        new_route = False
        end_note = ""
        if not terminated and remaining <= cfg.arrival_margin_m:
            truncated = at_limit  # arrival beats a route time-out
            log.completed = True
            log.ended_by = "arrived"
            self.route_logs.append(log)
            end_note = self._continuation_error or ""
            if not end_note and not truncated:
                end_note = self._start_next_route(ego, lane)
            if end_note:  # nowhere to go on from here: the episode ends with this route
                truncated = True
                self._episode_over = True
            else:
                new_route = not truncated
        elif terminated or truncated:
            # A cut by the episode step limit is not the route's own time limit: the metrics
            # leave such routes out (metrics.driving.aggregate). Both at once: the route's.
            log.ended_by = (infractions[0].kind if terminated
                            else "timeout" if timed_out else "episode_limit")
            self.route_logs.append(log)
        self._refresh_sumo_route(ts)
        state.route_xy = self.route.xy
        self._state = state
        info = {"routes_completed": self.routes_completed, "route_index": self._route_no,
                "route_progress": min(1.0, max(0.0, self._proj.s / self.route.length)),
                "new_route": new_route,
                "v_assigned": v_assigned, "action": applied, "lane": lane,
                "episode_step": self.steps, "episode_seed": self.episode_seed,
                "lateral": proj.lateral, "route_s": proj.s}
        if end_note:
            info["end_of_network"] = end_note
        if terminated or truncated:
            info["route_logs"] = list(self.route_logs)
        tm["bookkeeping"] += perf_counter() - t4
        return StepResult(state, float(reward), terms, infractions, terminated, truncated, info)

    def place_ego(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        """Test/scenario hook: put the ego's box centre at (x, y, yaw) with ``speed`` (policy
        mode). SUMO sees it there after the next step; the rules judge it from then on."""
        if self.ego_driver != "policy":
            raise RuntimeError("place_ego needs ego_driver='policy'")
        self.model.reset(x, y, yaw, speed)
        fx, fy = self.model.front_bumper
        self.session.ts.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, yaw_to_sumo_angle(yaw),
                                         keepRoute=2, matchThreshold=self.cfg.match_threshold_m)

    def set_ego_driver(self, driver: str) -> None:
        """Hand the ego to SUMO ("sumo": speed mode 31, normal lane changing) or take it back
        ("policy": speed mode 0, our bicycle model continues from the current pose and speed)."""
        if driver not in EGO_DRIVERS:
            raise ConfigError(f"ego_driver = {driver!r} must be one of {list(EGO_DRIVERS)}")
        if driver == self.ego_driver:
            return
        ts = self.session.ts
        x, y, yaw = self._sumo_ego_pose()
        v = float(ts.vehicle.getSpeed(EGO_ID))
        if driver == "sumo":
            self._last_road = ""
            self._refresh_sumo_route(ts)
            ts.vehicle.setSpeedMode(EGO_ID, 31)
            ts.vehicle.setLaneChangeMode(EGO_ID, 1621)  # SUMO's default
            ts.vehicle.setSpeedFactor(EGO_ID, self.cfg.autopilot_speed_factor)
        else:
            ts.vehicle.setSpeedMode(EGO_ID, 0)
            ts.vehicle.setLaneChangeMode(EGO_ID, 0)
            ts.vehicle.setSpeedFactor(EGO_ID, 5.0)
            self.model.reset(x, y, yaw, v)
        self.ego_driver = driver

    def close(self) -> None:
        """Release the process's SUMO (the next reset starts it again)."""
        if not self._closed and getattr(self.session, "owner", None) is self:
            self.session.close()
            self.session.owner = None
        self._closed = True

    def _say_where_routes_go(self) -> None:
        """One line on stderr (once per network and process) when routes cannot use the whole
        network: planned on its largest strongly connected component, or "open" (a tree)."""
        # networkx (via gp3_ros.rules): loaded on first use, not at import
        from gp3_ros.rules.route import planning_graph

        g = planning_graph(self.index)
        key = str(self.town.net_path)
        if (g.mode == "open" or len(g.planning) < len(g.edges)) and key not in _SAID:
            _SAID.add(key)
            logging.getLogger("gp3_ros.world").warning("%s: %s", self.town.name, g.note)

    # ------------------------------------------------------------------ ego placement
    def _define_ego_type(self) -> None:
        ts, e = self.session.ts, self.cfg.ego
        # with user demand DEFAULT_VEHTYPE may be the user's (a distribution): SUMO's own base
        ts.vehicletype.copy(EGO_BASE_TYPE if self.route_files else "DEFAULT_VEHTYPE", EGO_TYPE)
        ts.vehicletype.setLength(EGO_TYPE, e.length)
        ts.vehicletype.setWidth(EGO_TYPE, e.width)
        ts.vehicletype.setMaxSpeed(EGO_TYPE, e.max_speed)
        ts.vehicletype.setColor(EGO_TYPE, (255, 0, 0, 255))
        if self.ego_driver == "sumo":
            ts.vehicletype.setImperfection(EGO_TYPE, 0.0)  # smooth and deterministic
            ts.vehicletype.setAccel(EGO_TYPE, min(2.6, e.max_accel))
            ts.vehicletype.setDecel(EGO_TYPE, min(4.5, e.max_decel))

    def _spawn(self) -> None:
        """Pick a route whose start is free of traffic and insert the ego there."""
        ses, ts, cfg = self.session, self.session.ts, self.cfg
        err = "no attempt"
        for attempt in range(cfg.spawn_attempts):
            route, self._first_route = self._first_route or self._plan(), None
            if ses.feeder is not None:
                ses.feeder.cover(ts, [route.edges], ses.time)
            s0 = min(cfg.spawn_offset_m, 0.5 * route.length)
            p = route.point_at(s0)
            if not self._clear(p, cfg.spawn_clearance_m):
                err = "spawn points occupied"
                continue
            lane0 = str(route.lane_ids[0])
            li = self.index.lanes[lane0]
            rid = f"gp3_route_{self.episode}_{attempt}"
            ts.route.add(rid, route.edges)
            front_pos = min(li.length - 0.1, s0 + 0.5 * cfg.ego.length)
            ts.vehicle.add(EGO_ID, rid, typeID=EGO_TYPE, departLane=str(li.index),
                           departPos=f"{front_pos:.3f}", departSpeed="0")
            ses.step()
            if EGO_ID not in ts.vehicle.getIDList():
                ts.vehicle.remove(EGO_ID)
                ses.step()
                err = "insertion blocked"
                continue
            self.route = route
            yaw = route.heading_at(s0)
            if self.ego_driver == "policy":
                ts.vehicle.setSpeedMode(EGO_ID, 0)
                ts.vehicle.setLaneChangeMode(EGO_ID, 0)
                ts.vehicle.setSpeedFactor(EGO_ID, 5.0)
                self.model.reset(float(p[0]), float(p[1]), yaw, 0.0)
                fx, fy = self.model.front_bumper
                ts.vehicle.moveToXY(EGO_ID, "", -1, fx, fy, yaw_to_sumo_angle(yaw), keepRoute=2,
                                    matchThreshold=cfg.match_threshold_m)
            else:
                ts.vehicle.setSpeedFactor(EGO_ID, cfg.autopilot_speed_factor)
                x, y, yaw = self._sumo_ego_pose()
                self.model.reset(x, y, yaw, 0.0)
            return
        raise InputError(f"{self.town.name}: could not spawn the ego in {cfg.spawn_attempts} "
                         f"attempts ({err})")

    def _clear(self, p: np.ndarray, radius: float) -> bool:
        if radius <= 0:
            return True
        ts = self.session.ts
        ids = ts.vehicle.getIDList()
        if not ids:
            return True
        xy = np.array([ts.vehicle.getPosition(v) for v in ids])
        return bool(np.min(np.hypot(*(xy - p).T)) > radius)

    def _sumo_ego_pose(self) -> tuple[float, float, float]:
        ts = self.session.ts
        fx, fy = ts.vehicle.getPosition(EGO_ID)
        yaw = float(sumo_angle_to_yaw(ts.vehicle.getAngle(EGO_ID)))
        h = 0.5 * self.cfg.ego.length
        return fx - h * math.cos(yaw), fy - h * math.sin(yaw), yaw

    def _ego_lost(self) -> bool:
        """Did SUMO remove the ego (it passed the end of its SUMO route)? The route extension
        should prevent it; if it happens anyway the episode ends (truncated), it never crashes."""
        return EGO_ID in self.session.ts.simulation.getArrivedIDList()

    def _lost_result(self) -> StepResult:
        log = self._log
        log.ended_by = "ego_lost"
        log.end_time = self.session.time
        self.route_logs.append(log)
        self._state.time = self.session.time
        info = {"routes_completed": self.routes_completed, "route_index": self._route_no,
                "route_progress": min(1.0, max(0.0, self._proj.s / self.route.length)),
                "new_route": False, "v_assigned": 0.0, "action": np.zeros(2), "lane": "",
                "episode_step": self.steps, "episode_seed": self.episode_seed,
                "lateral": self._proj.lateral, "route_s": self._proj.s, "ego_lost": True,
                "route_logs": list(self.route_logs)}
        self._state_lost = True
        return StepResult(self._state, 0.0, {}, [], False, True, info)

    def _follow_sumo_ego(self, prev: EgoState) -> np.ndarray:
        """Read SUMO's ego move and recover the action our model would have needed."""
        ts = self.session.ts
        x, y, yaw = self._sumo_ego_pose()
        v1 = float(ts.vehicle.getSpeed(EGO_ID))
        dyaw = math.atan2(math.sin(yaw - prev.yaw), math.cos(yaw - prev.yaw))
        a = self.model.invert(prev.speed, v1, dyaw)
        m = self.model
        m.reset(x, y, yaw, v1)
        m.yaw_rate = dyaw / self.cfg.step_length
        m.controls = split_action(a)
        return a

    # ------------------------------------------------------------------ state
    def _observe(self, u: EgoControls) -> tuple[WorldState, str]:
        ses, ts, m, e = self.session, self.session.ts, self.model, self.cfg.ego
        vx, vy = m.body_velocity()
        cx, cy = m.center
        ego = EgoState(cx, cy, m.yaw, m.v, vx, vy, u.steer, u.throttle, u.brake, e.length,
                       e.width)
        veh, per = ses.nearby()
        self._person_names = per.sumo_ids
        self._vehicle_names = veh.sumo_ids
        lane = ts.vehicle.getLaneID(EGO_ID)
        self._tls = ses.tls_states((cx, cy), self.cfg.signal_read_radius_m)
        lights = StopLines(self.index.light_lines, self.index.light_states(self._tls))
        self._light_stops = self.index.light_stops(self._tls)
        state = WorldState(time=ses.time, town=self.town.name, ego=ego, vehicles=veh.agents,
                           pedestrians=per.agents, lights=lights, stop_signs=self._stop_signs,
                           route_xy=self.route.xy)
        return state, lane

    def _stop_sign_states(self, obeyed: np.ndarray) -> StopLines:
        """The stop-sign lines with the ones the ego obeyed as LIGHT_GREEN (not drawn: the
        sign is done with), the others LIGHT_RED; the shared static object when none is."""
        if not len(obeyed):
            return self._stop_signs
        st = self._stop_signs.state.copy()
        st[obeyed] = LIGHT_GREEN
        return StopLines(self._stop_signs.segments, st)

    def _with_turns_on_red(self, stops: StopLines, rows: np.ndarray, obeyed: np.ndarray
                           ) -> StopLines:
        """The stop-sign lines plus the light lines showing a turn on red (``s``: stop, then
        go): drawn as stop-sign lines over the light until the ego obeyed them, as signs are."""
        seg = np.concatenate([stops.segments, self.index.light_lines[rows]])
        st = np.concatenate([stops.state, np.where(obeyed, LIGHT_GREEN, LIGHT_RED)
                             .astype(np.int8)])
        return StopLines(seg, st)

    def _vehicle_lane(self, i: int) -> tuple[str, float]:
        """SUMO lane of the i-th vehicle of the current state and its position along it (asked
        only for the few within reach of the ego: the monitor judges one wholly on a normal lane
        along that lane)."""
        v = self.session.ts.vehicle
        name = self._vehicle_names[i]
        return v.getLaneID(name), v.getLanePosition(name)

    def _person_lane(self, i: int) -> str:
        """SUMO lane of the i-th pedestrian of the current state (asked only for the few that
        touch the ego: the monitor tells people on a walking area from people on the road)."""
        return self.session.ts.person.getLaneID(self._person_names[i])

    # ------------------------------------------------------------------ routes
    def _new_route_log(self) -> None:
        self._log = RouteLog(index=self._route_no, episode_seed=self.episode_seed,
                             length_m=float(self.route.length), start_time=self.session.time,
                             end_time=self.session.time)

    def _plan(self, start_edge: str | None = None):
        """A mission route (rules.plan_route) on the planning graph: at least the configured
        length where the network allows it, else any length. In an "open" network (no large
        strongly connected component) a destination that can be continued is preferred."""
        # networkx (via gp3_ros.rules): loaded on first use, not at import
        from gp3_ros.rules.route import plan_route, planning_graph

        graph = planning_graph(self.index)
        route = None
        for _ in range(1 if graph.mode == "scc" else 10):
            try:
                route = plan_route(self.index, self.rng, self.rules.min_route_length_m,
                                   start_edge=start_edge, max_length_m=self.max_route_length_m)
            except InputError:
                # e.g. nothing long enough (or short enough) from here: accept any length
                try:
                    route = plan_route(self.index, self.rng, 0.0, start_edge=start_edge,
                                       max_length_m=self.max_route_length_m)
                except InputError:
                    route = plan_route(self.index, self.rng, 0.0, start_edge=start_edge)
            if graph.succ.get(route.edges[-1]):
                break
        return route

    def _plan_next(self) -> None:
        """Plan the route after this one (from its last edge) and extend SUMO's route of the
        ego; where nothing can follow, remember why (the episode then ends on arrival)."""
        try:
            nxt = self._plan(start_edge=self.route.edges[-1])
        except InputError as e:
            self._next_edges = []
            self._continuation_error = f"no route continues from {self.route.edges[-1]}: {e}"
            return
        self._next_edges = list(nxt.edges)
        if self.session.feeder is not None:  # bounded demand: the region follows the routes
            self.session.feeder.cover(self.session.ts, [
                self.route.edges[self._ego_edge_index():], self._next_edges], self.session.time)
        # The current route continued by the next one: v_assigned looks through the route end
        # (a red light right behind it must slow the ego down before it arrives).
        from gp3_ros.rules.route import build_route

        r = self.route
        try:
            self._ahead = build_route(self.index, r.edges + self._next_edges[1:],
                                      start_xy=r.xy[0], start_lane=str(r.lane_ids[0]))
            self._ahead_proj = self._ahead.project(self._state.ego.xy)
        except InputError:
            self._ahead = None
        ts = self.session.ts
        cur = list(ts.vehicle.getRoute(EGO_ID))
        ri = max(0, ts.vehicle.getRouteIndex(EGO_ID))
        tail = cur[ri:]
        if tail and tail[-1] == self._next_edges[0]:
            try:
                ts.vehicle.setRoute(EGO_ID, tail + self._next_edges[1:])
            except ts.TraCIException:
                pass  # the policy ego is off its SUMO route; _refresh_sumo_route re-sets it

    def _ego_edge_index(self) -> int:
        """Index in ``route.edges`` of the edge the ego is on (a junction counts as the edge
        before it), from its projection on the route."""
        r, idx = self.route, self.index
        lane_id = str(r.lane_ids[min(self._proj.index + 1, len(r.lane_ids) - 1)])
        li = idx.lanes.get(lane_id)
        if li is None:
            return len(r.edges) - 1
        edge = idx.lanes[idx.internal_link[lane_id][0]].edge \
            if li.internal and lane_id in idx.internal_link else li.edge
        for k in range(len(r.edges) - 1, -1, -1):
            if r.edges[k] == edge:
                return k
        return len(r.edges) - 1

    def _start_next_route(self, ego: EgoState, lane: str) -> str:
        """Start the next route at the ego. It runs from the edge the ego is on (the end of the
        arrived route may lie on an edge shorter than the arrival margin, ahead of the ego) into
        the planned continuation. Returns '' or, when no route can start here, why not."""
        # networkx (via gp3_ros.rules): loaded on first use, not at import
        from gp3_ros.rules.route import build_route, plan_route

        if self._next_edges is None:
            self._plan_next()
        if not self._next_edges:
            return self._continuation_error or "no route continues from here"
        edges = self.route.edges[self._ego_edge_index():] + self._next_edges[1:]
        start_lane = lane if self.index.lanes.get(lane) is not None and \
            self.index.lanes[lane].edge == edges[0] else None
        try:
            route = build_route(self.index, edges, start_xy=ego.xy, start_lane=start_lane,
                                end_offset_m=5.0)
        except InputError:
            try:
                route = plan_route(self.index, self.rng, self.rules.min_route_length_m,
                                   start_xy=ego.xy, start_yaw=ego.yaw,
                                   max_length_m=self.max_route_length_m)
            except InputError as e:
                return f"no route starts at the ego: {e}"
        self.route = route
        if self.session.feeder is not None:
            self.session.feeder.cover(self.session.ts, [route.edges], self.session.time)
        self._next_edges = None
        self._ahead = None
        self._route_no += 1
        self._proj = route.project(ego.xy)
        self._new_route_log()
        self.rules.reset(route)
        self._last_road = ""
        return ""

    def _refresh_sumo_route(self, ts) -> None:
        """When the ego enters a planned edge, make SUMO's route the rest of the plan."""
        road = ts.vehicle.getRoadID(EGO_ID)
        if road == self._last_road:
            return
        self._last_road = road
        if not road or road.startswith(":"):
            return
        edges = self.route.edges
        try:
            j = edges.index(road)
        except ValueError:
            return
        plan = edges[j:] + (self._next_edges[1:] if self._next_edges else [])
        if self.session.feeder is not None:  # bounded demand: the region moves with the ego
            self.session.feeder.cover(ts, [plan], self.session.time)
        cur = ts.vehicle.getRoute(EGO_ID)
        ri = ts.vehicle.getRouteIndex(EGO_ID)
        if tuple(cur[ri:]) != tuple(plan):
            try:
                ts.vehicle.setRoute(EGO_ID, plan)
            except ts.TraCIException:
                pass


class _Rules:
    """Thin adapter over gp3_ros.rules, called exactly as its package docstring prescribes."""

    def __init__(self, index, rules_config) -> None:
        # networkx (via gp3_ros): loaded on first use, not at import
        from gp3_ros import rules
        from gp3_ros.rules.config import load_rules_config

        self.index = index
        self.mod = rules
        self.cfg = rules_config if rules_config is not None else load_rules_config()
        self.monitor = rules.InfractionMonitor(index, self.cfg)
        self.v_max = float(self.cfg.assigned_speed.v_max_mps)
        self.min_route_length_m = float(self.cfg.route.min_length_m)

    def reset(self, route) -> None:
        self.monitor.reset(route)

    def assigned_speed(self, state: WorldState, route, proj, light_stops=None) -> float:
        return float(self.mod.assigned_speed(
            self.index, route, proj, state.ego, state.vehicles, state.pedestrians,
            state.lights.state, self.cfg,
            distance_since_stop=self.monitor.distance_since_stop,
            light_stops_by_line=light_stops))

    def turn_on_red_lines(self, state: WorldState, route, proj, light_stops):
        return self.mod.turn_on_red_lines(route, proj, state.ego,
                                          self.monitor.distance_since_stop, self.cfg,
                                          light_stops)

    def obeyed_stop_lines(self, state: WorldState, route, proj) -> np.ndarray:
        """Stop-sign lines the ego has obeyed, by the rule (and the distance since the last
        stop) that v_assigned used this step: the observation and the label agree. A lane
        with several links (straight, turns) has one line per link at the same place: all of
        them are done once the route's is."""
        lines = self.mod.obeyed_stop_lines(route, proj, state.ego,
                                           self.monitor.distance_since_stop, self.cfg)
        if not len(lines):
            return lines
        return np.flatnonzero(np.isin(self.index.stop_lane, self.index.stop_lane[lines]))

    def infractions(self, state: WorldState, lane: str, tls: dict, proj, v_assigned: float,
                    pedestrian_lane=None, vehicle_lane=None) -> list:
        si = self.mod.StepInput(state.time, state.ego, lane, state.vehicles, state.pedestrians,
                                tls, proj, v_assigned, pedestrian_lanes=pedestrian_lane,
                                vehicle_lanes=vehicle_lane)
        return list(self.monitor.step(si))

    def reward(self, ego, proj, v_assigned, steer, prev_steer, infractions, **route_progress):
        return self.mod.compute_reward(self.cfg, ego, proj, v_assigned, self.v_max, steer,
                                       prev_steer, infractions, **route_progress)
