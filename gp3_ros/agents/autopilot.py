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
    """

    #: speed P-gain (acc per m/s of error) of the labels
    GAIN = 0.5
    #: v_assigned at or below this (m/s) is a demand to stop: full brake
    STOP_TARGET_MPS = 0.05
    #: the version of the labels this expert gives (label files record it; older ones are
    #: converted on load: gp3_ros.training.dagger.upgrade_follower_labels)
    LABEL_VERSION = 2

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

    def act(self, state, info: dict | None = None) -> np.ndarray:
        w = self.world
        ego = state.ego
        route = w.route
        last = w.projection
        proj = route.project(ego.xy, last.index if last is not None else None)
        # Pure pursuit from the rear axle towards the route point lookahead ahead.
        m = w.model
        # Look ahead from the rear axle's projection (the pure-pursuit reference point).
        s_rear = proj.s - m.cfg.rear_to_center
        target = route.point_at(s_rear + self.lookahead_m + self.lookahead_s * ego.speed)
        dx, dy = target[0] - m.rx, target[1] - m.ry
        alpha = math.atan2(dy, dx) - m.yaw
        alpha = math.atan2(math.sin(alpha), math.cos(alpha))
        ld = max(1.0, math.hypot(dx, dy))
        delta = math.atan2(2.0 * m.cfg.wheelbase * math.sin(alpha), ld)
        steer = float(np.clip(-delta / m.cfg.max_steer, -1.0, 1.0))
        v_target = self.speed
        if v_target is None:
            v_target = float((info or {}).get("v_assigned", 5.0))
        if self.speed is None and v_target <= self.STOP_TARGET_MPS:
            acc = -1.0
        else:
            acc = float(np.clip(self.gain * (v_target - ego.speed), -1.0, 1.0))
        return np.array([acc, steer])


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
