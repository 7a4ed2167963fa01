"""Agents that drive a DrivingWorld without a learned policy: SUMO's autopilot and random actions.

The autopilot is our privileged reference and the source of imitation data: SUMO's own driver
model (Krauss car following, junction model, sublane lane changes at ``lateral_resolution``) drives
the ego along the mission route, and the world expresses every step in our action space by
inverting the bicycle model (:meth:`gp3_ros.world.ego_dynamics.BicycleModel.invert`): the
longitudinal equation solved for the observed speed change gives throttle or brake, the observed
curvature ``dyaw / ds`` gives the wheel angle ``atan(k * wheelbase)`` and so the steer. That
recovered action is ``StepResult.info["action"]`` and what :meth:`AutopilotAgent.act` returns
after the step.

An agent declares which ``ego_driver`` the world needs (:attr:`ego_driver`); ``act`` gets the
latest state and info and returns the action to pass to ``world.step`` (ignored by the world when
SUMO drives). :func:`hand_over` switches control mid-episode (e.g. a policy takes over from the
autopilot, or the autopilot rescues a policy), as the SUMO notes describe (speed mode 31 gives the
ego back to SUMO's safe driving, 0 takes it away).
"""

from __future__ import annotations

import math

import numpy as np

from gp3_ros.core.errors import InputError

AGENTS = ("autopilot", "random", "follower")


class AutopilotAgent:
    """SUMO drives; ``act`` returns the action recovered at the previous step (for logging)."""

    ego_driver = "sumo"
    name = "autopilot"

    def __init__(self, seed: int = 0) -> None:
        self.last_action = np.zeros(2)

    def reset(self, state) -> None:
        self.last_action = np.zeros(2)

    def act(self, state, info: dict | None = None) -> np.ndarray:
        if info and "action" in info:
            self.last_action = np.asarray(info["action"], dtype=np.float64)
        return self.last_action


class RandomAgent:
    """Uniform random actions in [-1, 1]^2 (optionally with a throttle bias), seeded."""

    ego_driver = "policy"
    name = "random"

    def __init__(self, seed: int = 0, acc_bias: float = 0.0) -> None:
        self.rng = np.random.default_rng(seed)
        self.acc_bias = float(acc_bias)

    def reset(self, state) -> None:
        pass

    def act(self, state=None, info: dict | None = None) -> np.ndarray:
        a = self.rng.uniform(-1.0, 1.0, size=2)
        a[0] = min(1.0, a[0] + self.acc_bias)
        return a


class RouteFollowerAgent:
    """A geometric policy-mode driver: pure pursuit on the mission route, speed held at a
    target (``speed`` m/s, or the world's v_assigned when ``speed`` is None) by a P-controller.

    It drives OUR bicycle model (ego_driver "policy"), so it exercises the same path as a learned
    policy; the infraction scenario tests script the ego with it (e.g. ``obey=False`` runs a red
    light at constant speed).

    Where the target is a stop (v_assigned below ``STOP_TARGET_MPS``: at a red light, a stop sign,
    a queue) it brakes fully, and holds the brake at standstill. The P-controller alone would
    ask for -gain * speed there: a brake that fades to nothing as the car slows, and a label of
    0 (coast) at a standstill, so a student imitating it crept over stop lines and left stop
    signs before it had stopped (docs/policy.md, "The stop rule").

    It pursues a path the car can drive (:meth:`reference`): the route's centre line, rounded
    where it bends tighter than the bicycle's turning radius (``wheelbase / tan(max_steer)``,
    4.0 m) times ``RADIUS_MARGIN``. SUMO's lane shapes are not bound by a wheelbase: the loop
    ramps of the interchanges (town04, town06) turn 127 deg on a shape that bends at 3.4 m, and
    pure pursuit on it saturated the steering and left the junction on the outside at any speed
    (docs/policy.md, "The expert in tight bends"). Rounding moves the path to the inside of the
    bend, as a driver takes it. The speed stays v_assigned's: the kinematic bicycle turns on
    the same circle at any speed, and the rounded path holds the ramp at 3-14 m/s, while a
    lateral-acceleration cap slowed ordinary turns too (docs/policy.md). ``LABEL_VERSION`` 3:
    labels of version 2 differ in bends and cannot be converted (the label files hold no
    route). Version 4: v_assigned waits for a gap before the route's lane changes (the merge
    rule, :mod:`gp3_ros.rules.assigned_speed`); labels of version 3 differ where a follower
    closed in on the lane changed into, and cannot be converted either.
    """

    #: speed P-gain (acc per m/s of error) of the labels
    GAIN = 0.5
    #: v_assigned at or below this (m/s) is a demand to stop: full brake
    STOP_TARGET_MPS = 0.05
    #: the version of the labels this expert gives (label files record it; version 1 is
    #: converted to 2 on load: gp3_ros.training.dagger.upgrade_follower_labels; 3 rounds bends;
    #: 4 waits for a gap before a lane change)
    LABEL_VERSION = 4
    #: the pursued path bends at no less than the turning radius times this
    RADIUS_MARGIN = 1.1
    #: the path's curvature at a point: the circle through the points this far (m) before and
    #: after it along the route
    CURVATURE_CHORD_M = 2.0
    #: at most this many rounding passes per route (each moves the offending points halfway to
    #: their neighbours' midpoint)
    MAX_ROUNDING_PASSES = 500

    ego_driver = "policy"
    name = "route_follower"

    def __init__(self, world, speed: float | None = None, lookahead_m: float = 2.5,
                 lookahead_s: float = 0.25, gain: float | None = None) -> None:
        self.world = world
        self.speed = speed
        self.lookahead_m = float(lookahead_m)  # look-ahead at standstill
        self.lookahead_s = float(lookahead_s)  # plus this many seconds of travel
        self.gain = float(self.GAIN if gain is None else gain)

    def reset(self, state) -> None:
        pass

    def reference(self, route, min_radius: float) -> tuple[np.ndarray, np.ndarray]:
        """``(xy (P, 2), curvature (P,))``: the path pursued, point for point with the route's
        (same arc-length stations ``route.s``), and its curvature (1/m).

        The route's centre line, where its curvature (:func:`chord_curvature`) exceeds
        ``1 / min_radius``, is rounded: those points and their neighbours within the chord move
        halfway to the midpoint of their two neighbours, repeated until no point exceeds it (or
        ``MAX_ROUNDING_PASSES``). Elsewhere the path is the route. Cached on the route (a new
        route is a new object; every follower of it shares the path), so a label stays a
        function of the state."""
        return route.derived(("follower_reference", float(min_radius), self.CURVATURE_CHORD_M,
                              self.MAX_ROUNDING_PASSES),
                             lambda: self._rounded(route, float(min_radius)))

    def _rounded(self, route, min_radius: float) -> tuple[np.ndarray, np.ndarray]:
        xy = np.array(route.xy, dtype=np.float64, copy=True)
        n = len(xy)
        spacing = float(np.median(np.diff(route.s))) if n > 1 else 1.0
        k = max(1, int(round(self.CURVATURE_CHORD_M / max(spacing, 1e-6))))
        kappa_max = 1.0 / min_radius
        kappa = chord_curvature(xy, k)
        if n > 2 * k + 2:
            for _ in range(self.MAX_ROUNDING_PASSES):
                bad = kappa > kappa_max
                bad[:k] = bad[n - k:] = False
                if not bad.any():
                    break
                move = np.convolve(bad, np.ones(2 * k + 1), "same") > 0
                move[0] = move[-1] = False
                i = np.flatnonzero(move)
                xy[i] += 0.5 * (0.5 * (xy[i - 1] + xy[i + 1]) - xy[i])
                kappa = chord_curvature(xy, k)
        return xy, kappa

    def act(self, state, info: dict | None = None) -> np.ndarray:
        w = self.world
        ego = state.ego
        route = w.route
        last = w.projection
        proj = route.project(ego.xy, last.index if last is not None else None)
        # Pure pursuit from the rear axle towards the reference point lookahead ahead.
        m = w.model
        c = m.cfg
        path, _ = self.reference(route, self.RADIUS_MARGIN * c.wheelbase / math.tan(c.max_steer))
        # Look ahead from the rear axle's projection (the pure-pursuit reference point).
        s_rear = proj.s - c.rear_to_center
        target = _point_at(route, path, s_rear + self.lookahead_m + self.lookahead_s * ego.speed)
        dx, dy = target[0] - m.rx, target[1] - m.ry
        alpha = math.atan2(dy, dx) - m.yaw
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        ld = max(1.0, math.hypot(dx, dy))
        delta = math.atan2(2.0 * c.wheelbase * math.sin(alpha), ld)
        steer = float(np.clip(-delta / c.max_steer, -1.0, 1.0))
        v_target = self.speed
        if v_target is None:
            v_target = float((info or {}).get("v_assigned", 5.0))
        if self.speed is None and v_target <= self.STOP_TARGET_MPS:
            acc = -1.0
        else:
            acc = float(np.clip(self.gain * (v_target - ego.speed), -1.0, 1.0))
        return np.array([acc, steer])


def chord_curvature(xy: np.ndarray, k: int) -> np.ndarray:
    """Per point i of a polyline: the curvature (1/m, >= 0) of the circle through points
    ``i - k``, ``i``, ``i + k`` (indices clipped at the ends; 0 where they are collinear)."""
    n = len(xy)
    i = np.arange(n)
    a, b, c = xy[np.clip(i - k, 0, n - 1)], xy, xy[np.clip(i + k, 0, n - 1)]
    ab, bc, ac = b - a, c - b, c - a
    cross = ab[:, 0] * bc[:, 1] - ab[:, 1] * bc[:, 0]
    den = np.hypot(*ab.T) * np.hypot(*bc.T) * np.hypot(*ac.T)
    return np.where(den > 1e-12, 2.0 * np.abs(cross) / np.maximum(den, 1e-12), 0.0)


def _point_at(route, path: np.ndarray, s: float) -> np.ndarray:
    """The point of ``path`` (stations ``route.s``) at arc length ``s`` (clamped)."""
    s = float(np.clip(s, 0.0, route.length))
    i = route.index_at(s)
    t = (s - route.s[i]) / max(route.s[i + 1] - route.s[i], 1e-9)
    return path[i] + t * (path[i + 1] - path[i])


#: which ego_driver each agent needs (known before the world exists)
AGENT_DRIVERS = {"autopilot": "sumo", "random": "policy", "follower": "policy"}


def make_agent(name: str, seed: int = 0, world=None):
    """``autopilot`` | ``random`` | ``follower`` (RouteFollowerAgent at v_assigned; needs
    ``world``)."""
    if name == "autopilot":
        return AutopilotAgent(seed)
    if name == "random":
        return RandomAgent(seed)
    if name == "follower":
        if world is None:
            raise InputError("the follower agent needs the world it drives in")
        return RouteFollowerAgent(world)
    raise InputError(f"--agent {name!r} is not known (known: {', '.join(AGENTS)})")


def hand_over(world, driver: str) -> None:
    """Switch who drives the ego of a running ``world`` ("sumo" or "policy")."""
    world.set_ego_driver(driver)
