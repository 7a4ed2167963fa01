"""The ego's own vehicle model: a kinematic bicycle driven by the paper's action ``[acc, steer]``.

Why our own model and not SUMO's: SUMO has no steering; the paper's policy outputs throttle/brake
and a steering angle. The ego is integrated here and *placed* into SUMO every step
(``moveToXY``), so the traffic reacts to it.

Model (reference point = rear-axle centre, so the rear axle turns on a circle of radius
``wheelbase / tan(delta)``)::

    delta   = -steer * max_steer                   (steer +1 = full RIGHT = negative yaw rate)
    a       = throttle * max_accel * (1 - v / max_speed)   - brake * max_decel
              - drag * v^2 - rolling * [v > 0]
    v'      = clip(v + a dt, 0, max_speed)         (no reversing)
    yaw'    = yaw + v_mid * tan(delta) / wheelbase * dt     (v_mid = (v + v') / 2)
    x', y'  = exact arc of the rear axle for that yaw change

The box centre lies ``rear_to_center`` ahead of the rear axle on the heading; SUMO's front bumper
``length / 2`` ahead of the centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gp3_ros.core.config import param
from gp3_ros.core.errors import ConfigError


@dataclass
class EgoConfig:
    wheelbase: float = param(2.8, "distance front to rear axle (m)", 0.5, 10.0)
    rear_to_center: float = param(1.4, "rear axle to box centre along the heading (m)", 0.0, 5.0)
    length: float = param(4.5, "ego box length (m)", 1.0, 20.0)
    width: float = param(1.8, "ego box width (m); SUMO's passenger default, which its junction "
                                   "geometry is laid out for", 0.5, 4.0)
    max_steer_deg: float = param(35.0, "front-wheel angle at |steer| = 1 (degrees)", 1.0, 80.0)
    max_accel: float = param(3.5, "acceleration at throttle = 1 from standstill (m/s^2)", 0.1, 15.0)
    max_decel: float = param(8.0, "deceleration at brake = 1 (m/s^2)", 0.1, 15.0)
    drag: float = param(4.0e-4, "aerodynamic drag coefficient per unit mass (1/m): a -= drag v^2",
                        0.0, 0.1)
    rolling: float = param(0.1, "rolling resistance deceleration when moving (m/s^2)", 0.0, 2.0)
    max_speed: float = param(25.0, "top speed (m/s); throttle fades linearly to 0 at it", 1.0, 60.0)

    def validate(self) -> None:
        if self.rear_to_center > self.length / 2 + self.wheelbase:
            raise ConfigError(f"ego.rear_to_center = {self.rear_to_center} is beyond the vehicle")

    @property
    def max_steer(self) -> float:
        return math.radians(self.max_steer_deg)


@dataclass
class EgoControls:
    """Throttle and brake in [0, 1], steer in [-1, 1] (+1 = right), from one action."""

    throttle: float
    brake: float
    steer: float


def split_action(action) -> EgoControls:
    """Paper's ``a = [acc, steer]``: acc > 0 -> throttle, acc < 0 -> brake (both clipped to 1).

    Non-finite actions are rejected rather than silently integrated into NaN positions.
    """
    try:
        if isinstance(action, np.ndarray):
            action = action.reshape(-1)
        if len(action) != 2:
            raise ValueError
        acc, steer = float(action[0]), float(action[1])
    except (TypeError, ValueError):
        raise ValueError(f"action must be 2 finite numbers [acc, steer], got {action!r}") from None
    if not (math.isfinite(acc) and math.isfinite(steer)):
        raise ValueError(f"action must be 2 finite numbers [acc, steer], got {action!r}")
    acc = min(1.0, max(-1.0, acc))
    steer = min(1.0, max(-1.0, steer))
    return EgoControls(max(acc, 0.0), max(-acc, 0.0), steer)


class BicycleModel:
    """State and integration of the ego (see the module docstring for the equations)."""

    def __init__(self, config: EgoConfig, dt: float = 0.1) -> None:
        self.cfg = config
        self.dt = float(dt)
        self.rx = self.ry = self.yaw = self.v = 0.0
        self.yaw_rate = 0.0
        self.controls = EgoControls(0.0, 0.0, 0.0)

    # --- state in centre coordinates ------------------------------------------------------
    def reset(self, x: float, y: float, yaw: float, speed: float = 0.0) -> None:
        """Place the ego with its box centre at (x, y)."""
        d = self.cfg.rear_to_center
        self.rx, self.ry = x - d * math.cos(yaw), y - d * math.sin(yaw)
        self.yaw, self.v = float(yaw), float(max(0.0, speed))
        self.yaw_rate = 0.0
        self.controls = EgoControls(0.0, 0.0, 0.0)

    @property
    def center(self) -> tuple[float, float]:
        d = self.cfg.rear_to_center
        return self.rx + d * math.cos(self.yaw), self.ry + d * math.sin(self.yaw)

    @property
    def front_bumper(self) -> tuple[float, float]:
        """What SUMO's ``moveToXY`` / ``getPosition`` refer to."""
        d = self.cfg.rear_to_center + 0.5 * self.cfg.length
        return self.rx + d * math.cos(self.yaw), self.ry + d * math.sin(self.yaw)

    def body_velocity(self) -> tuple[float, float]:
        """(vx forward, vy left) of the box centre in the ego frame."""
        return self.v, self.yaw_rate * self.cfg.rear_to_center

    # --- dynamics --------------------------------------------------------------------------
    def longitudinal_accel(self, v: float, throttle: float, brake: float) -> float:
        c = self.cfg
        a = throttle * c.max_accel * max(0.0, 1.0 - v / c.max_speed) - brake * c.max_decel
        a -= c.drag * v * v
        if v > 0.0:
            a -= c.rolling
        return a

    def step(self, action) -> EgoControls:
        """Advance one ``dt`` under ``action`` = [acc, steer]; returns the applied controls."""
        u = split_action(action)
        c, dt = self.cfg, self.dt
        v0 = self.v
        v1 = min(c.max_speed, max(0.0, v0 + self.longitudinal_accel(v0, u.throttle, u.brake) * dt))
        delta = -u.steer * c.max_steer
        k = math.tan(delta) / c.wheelbase  # curvature of the rear-axle path (1/m)
        ds = 0.5 * (v0 + v1) * dt
        dyaw = ds * k
        if abs(dyaw) < 1e-9:
            self.rx += ds * math.cos(self.yaw)
            self.ry += ds * math.sin(self.yaw)
        else:  # exact arc
            r = 1.0 / k
            self.rx += r * (math.sin(self.yaw + dyaw) - math.sin(self.yaw))
            self.ry -= r * (math.cos(self.yaw + dyaw) - math.cos(self.yaw))
        self.yaw = math.atan2(math.sin(self.yaw + dyaw), math.cos(self.yaw + dyaw))
        self.v = v1
        self.yaw_rate = dyaw / dt
        self.controls = u
        return u

    # --- inverse (autopilot action recovery) -----------------------------------------------
    def invert(self, v0: float, v1: float, dyaw: float) -> np.ndarray:
        """The action that makes this model go from speed ``v0`` to ``v1`` while turning by
        ``dyaw`` in one step (clipped to [-1, 1]^2): used to express SUMO's driving in our action
        space. Throttle solves the longitudinal equation for the observed acceleration; steer
        comes from the curvature ``dyaw / ds`` through ``delta = atan(k * wheelbase)``."""
        c, dt = self.cfg, self.dt
        a_obs = (v1 - v0) / dt
        resist = c.drag * v0 * v0 + (c.rolling if v0 > 0.0 else 0.0)
        need = a_obs + resist
        if v1 <= 0.0 and v0 <= 0.0:
            acc = 0.0  # standing still: the model stays put without any command
        elif need >= 0.0:
            gain = c.max_accel * max(1e-3, 1.0 - v0 / c.max_speed)
            acc = need / gain
        else:
            acc = need / c.max_decel
        ds = 0.5 * (v0 + v1) * dt
        if ds > 1e-3:
            delta = math.atan(dyaw / ds * c.wheelbase)
            steer = -delta / c.max_steer
        else:
            steer = 0.0
        return np.clip(np.array([acc, steer], dtype=np.float64), -1.0, 1.0)
