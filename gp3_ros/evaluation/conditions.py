"""Driving conditions as a layer around a DrivingWorld: SUMO has no weather, so each condition
shifts what a BEV planner perceives and how the world behaves.

The layer touches the world only from outside, in three places:

- **config overrides** before the world is built (:meth:`ConditionLayer.world_config`): the ego's
  grip (``ego.max_accel`` / ``ego.max_decel``). They bind our bicycle model and, when SUMO drives
  the ego (autopilot), its vType (the world caps it at 2.6 / 4.5 m/s^2 and these values).
- **libsumo calls after reset** (:meth:`ConditionLayer.on_reset`): background drivers' Krauss
  sigma, headway tau, action step (reaction time) and impatience on every vehicle vType except the
  ego's; and scripted jaywalkers (:meth:`ConditionLayer.before_step`): a person added next to the
  route ahead of the ego walks straight across the carriageway (``person.moveToXY``, free
  placement), away from any crossing; SUMO's drivers do not yield to it, the world reads it as
  every other pedestrian and the infraction monitor judges contacts with it.
- **a perception filter between world and agent** (:meth:`ConditionLayer.perceive`): Gaussian
  noise on the tracked objects' position, heading and speed, per-step drop-outs, and latency (the
  other road users and the lights as they were ``latency_steps`` steps ago; the ego's own state,
  its route and the time stay current). The world, its rules and the metrics keep the true state.

Privileged references read the truth: the autopilot is SUMO itself and the follower reads the
world's v_assigned and pose, so perception conditions change nothing for them; only agents that
act on the state they are handed (the learned policies) see them. World conditions (grip, drivers,
jaywalkers) apply to every agent.

Everything random is drawn from one generator seeded by the episode seed, so a route under a
condition reproduces exactly.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque

import numpy as np

from gp3_ros.core.state import AgentArray, WorldState
from gp3_ros.evaluation.config import Condition
from gp3_ros.world.sumo_session import EGO_TYPE

JAYWALKER_PREFIX = "gp3_jaywalker_"
_PERSON_TYPE = "DEFAULT_PEDTYPE"


_JUNCTIONS: dict[str, np.ndarray] = {}


def _junction_xy(index) -> np.ndarray:
    """(J, 2) positions of the network's junctions (nodes joining 3 or more neighbours), per net."""
    key = str(index.net_path)
    xy = _JUNCTIONS.get(key)
    if xy is None:
        pts = []
        for n in index.net.getNodes():
            near = ({e.getFromNode().getID() for e in n.getIncoming()}
                    | {e.getToNode().getID() for e in n.getOutgoing()}) - {n.getID()}
            if len(near) >= 3:
                pts.append(n.getCoord()[:2])
        xy = _JUNCTIONS[key] = np.array(pts, dtype=np.float64).reshape(-1, 2)
    return xy


class ConditionLayer:
    """Applies one :class:`Condition` to episodes of a world (module docstring)."""

    def __init__(self, condition: Condition, name: str = "") -> None:
        self.condition = condition
        self.name = name
        self.rng = np.random.default_rng(0)
        self._history: deque = deque(maxlen=condition.latency_steps + 1)
        self._walkers: dict[str, tuple[np.ndarray, np.ndarray, float, float]] = {}
        self._pending: dict[str, tuple[np.ndarray, np.ndarray, float]] = {}
        self._next_walker_t = math.inf
        self._walker_no = 0

    # ------------------------------------------------------------------ before the world
    def world_config(self, cfg):
        """``cfg`` (a WorldConfig) with this condition's ego grip."""
        c = self.condition
        ego = cfg.ego
        changes = {}
        if c.ego_max_accel is not None:
            changes["max_accel"] = float(c.ego_max_accel)
        if c.ego_max_decel is not None:
            changes["max_decel"] = float(c.ego_max_decel)
        if not changes:
            return cfg
        return dataclasses.replace(cfg, ego=dataclasses.replace(ego, **changes))

    @property
    def perturbs_perception(self) -> bool:
        c = self.condition
        return bool(c.position_noise_m or c.yaw_noise_deg or c.speed_noise_mps or c.dropout_prob
                    or c.latency_steps)

    # ------------------------------------------------------------------ episode
    def on_reset(self, world, state: WorldState, episode_seed: int) -> WorldState:
        """Seed the layer, set the background drivers, plan the first jaywalker; returns what
        the agent perceives of the first state."""
        c = self.condition
        self.rng = np.random.default_rng([int(episode_seed), 0x6770])
        self._history.clear()
        self._walkers.clear()
        self._pending.clear()
        self._walker_no = 0
        self._set_drivers(world)
        self._next_walker_t = (state.time + float(self.rng.uniform(0.3, 1.0))
                               * c.jaywalker_interval_s if c.jaywalker_interval_s > 0
                               else math.inf)
        return self.perceive(state)

    def _set_drivers(self, world) -> None:
        c = self.condition
        if all(v is None for v in (c.driver_sigma, c.driver_tau_s, c.driver_action_step_s,
                                   c.driver_impatience)):
            return

        vt = world.session.ts.vehicletype
        for tid in vt.getIDList():
            if tid == EGO_TYPE or vt.getVehicleClass(tid) in ("pedestrian", "ignoring"):
                continue
            if c.driver_sigma is not None:
                vt.setImperfection(tid, float(c.driver_sigma))
            if c.driver_tau_s is not None:
                vt.setTau(tid, float(c.driver_tau_s))
            if c.driver_action_step_s is not None:
                vt.setActionStepLength(tid, float(c.driver_action_step_s), True)
            if c.driver_impatience is not None:
                vt.setImpatience(tid, float(c.driver_impatience))

    def before_step(self, world) -> None:
        """Move the jaywalkers for the coming step; start a new one when it is time."""
        if self.condition.jaywalker_interval_s <= 0:
            return
        ts = world.session.ts
        t = world.session.time
        # A person added in the last step has departed now and may be placed freely.
        for pid, (a, b, speed) in list(self._pending.items()):
            self._walkers[pid] = (a, b, speed, t)
            del self._pending[pid]
        for pid, (a, b, speed, t0) in list(self._walkers.items()):
            d = b - a
            length = float(np.hypot(*d))
            walked = speed * (t + world.cfg.step_length - t0)
            if walked >= length:
                try:
                    ts.person.remove(pid)
                except ts.TraCIException:
                    pass
                del self._walkers[pid]
                continue
            p = a + d * (walked / length)
            angle = (90.0 - math.degrees(math.atan2(d[1], d[0]))) % 360.0
            try:
                if ts.person.getLaneID(pid).startswith(":"):
                    raise ts.TraCIException("mapped into a junction")  # crossings crash SUMO
                ts.person.moveToXY(pid, "", float(p[0]), float(p[1]), angle, keepRoute=2)
            except ts.TraCIException:
                try:
                    ts.person.remove(pid)
                except ts.TraCIException:
                    pass
                del self._walkers[pid]
        if t >= self._next_walker_t:
            self._next_walker_t = t + self.condition.jaywalker_interval_s
            self._add_jaywalker(world)

    def _add_jaywalker(self, world) -> None:
        c = self.condition
        route, proj = world.route, world.projection
        if route is None or proj is None:
            return
        s = proj.s + float(self.rng.uniform(c.jaywalker_min_ahead_m, c.jaywalker_max_ahead_m))
        side = 1.0 if self.rng.random() < 0.5 else -1.0
        if s >= route.length:
            return
        p = np.asarray(route.point_at(s), dtype=np.float64)
        nodes = _junction_xy(world.index)
        if len(nodes) and np.min(np.hypot(*(nodes - p).T)) < c.jaywalker_junction_clearance_m:
            return  # not mid-block: try again at the next interval
        h = float(route.heading_at(s))
        normal = np.array([-math.sin(h), math.cos(h)])
        a, b = p + side * c.jaywalker_offset_m * normal, p - side * c.jaywalker_offset_m * normal
        ts = world.session.ts
        pid = f"{JAYWALKER_PREFIX}{self._walker_no}"
        self._walker_no += 1
        for edge in route.edges:  # any edge a person may stand on; moveToXY places it after
            try:
                ts.person.add(pid, edge, 0.0, depart=-3, typeID=_PERSON_TYPE)
                ts.person.appendWaitingStage(pid, 3600.0)
            except ts.TraCIException:
                try:
                    ts.person.remove(pid)
                except ts.TraCIException:
                    pass
                continue
            self._pending[pid] = (a, b, float(c.jaywalker_speed_mps))
            return

    @property
    def active_jaywalkers(self) -> int:
        return len(self._walkers) + len(self._pending)

    # ------------------------------------------------------------------ perception
    def perceive(self, state: WorldState) -> WorldState:
        """What the agent perceives of the true ``state`` under this condition."""
        if not self.perturbs_perception:
            return state
        self._history.append((state.vehicles, state.pedestrians, state.lights))
        vehicles, pedestrians, lights = self._history[0]  # latency_steps old (or the oldest)
        return dataclasses.replace(state, vehicles=self._noisy(vehicles),
                                   pedestrians=self._noisy(pedestrians), lights=lights)

    def _noisy(self, agents: AgentArray) -> AgentArray:
        c = self.condition
        n = len(agents)
        if n == 0:
            return agents
        rng = self.rng
        if c.dropout_prob > 0:
            keep = rng.random(n) >= c.dropout_prob
            agents = agents.select(keep)
            n = len(agents)
            if n == 0:
                return agents
        xy = agents.xy + (rng.normal(0.0, c.position_noise_m, (n, 2)) if c.position_noise_m
                          else 0.0)
        yaw = agents.yaw + (rng.normal(0.0, math.radians(c.yaw_noise_deg), n)
                            if c.yaw_noise_deg else 0.0)
        yaw = (yaw + np.pi) % (2.0 * np.pi) - np.pi
        speed = agents.speed + (rng.normal(0.0, c.speed_noise_mps, n) if c.speed_noise_mps
                                else 0.0)
        return AgentArray(agents.ids.copy(), np.asarray(xy, np.float64),
                          np.asarray(yaw, np.float64), np.maximum(speed, 0.0),
                          agents.length.copy(), agents.width.copy())
