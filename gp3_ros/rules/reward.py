"""The paper's reward R = r_route + r_halt + r_vel + r_pos + r_hd + r_act (+ documented r_term).

With the constants of ``config/rules.yaml`` section ``reward`` (paper values by default):

- r_route = route_penalty (-1) if the route deviation delta >= route_deviation_m (3.5 m), else 0;
  delta = ``projection.deviation``: the distance to the route centre line outside the band of
  same-direction lanes of the route's road (= the distance on one-lane roads; lane changes on
  multi-lane roads are not deviations, as in CARLA).
- r_halt  = halt_penalty (-1) if v <= halt_speed_mps (0.1 m/s), else 0. Deviation (on by default,
  ``halt_requires_assigned``): only while v_assigned > halt_assigned_min_mps (0.5 m/s). The paper's
  plain rule punishes every wait at a red light, a stop line or behind a queue with -1 per step
  while r_vel already rewards v = v_assigned = 0 with +1: the sum (0) then ranks waiting below
  driving on, i.e. it rewards running lights up to the terminal step. Set it false for the
  paper's literal rule.
- r_vel   = 1 - |v - v_assigned| / v_max.
- r_pos   = -position_coef (0.5) * distance of the ego centre to the route centre line (m).
- r_hd    = -heading_coef (1) * |wrap(ego yaw - route tangent yaw)| (rad).
- r_act   = action_penalty (-0.1) if |steer_t - steer_{t-1}| > action_threshold (0.01), else 0.
- r_term  = terminal_penalty (-1) at a terminating infraction other than route_deviation and
  blocked (these already get r_route / r_halt). The paper says the agent "is penalized, and the
  episode is terminated" on collisions and light/stop-sign violations but names no term; this is
  Roach's -1 on termination. 0 disables it (then R is exactly the six paper terms).

v is the ego's signed speed along its heading (``EgoState.speed``).
"""

from __future__ import annotations

import numpy as np

from gp3_ros.core.state import EgoState
from gp3_ros.rules.route import RouteProjection

_NOT_TERMINAL_PENALISED = ("route_deviation", "blocked")


def compute_reward(config, ego: EgoState, projection: RouteProjection, v_assigned: float,
                   v_max: float, steer: float, prev_steer: float, infractions=()
                   ) -> tuple[float, dict[str, float]]:
    """``(R, {"r_route", "r_halt", "r_vel", "r_pos", "r_hd", "r_act", "r_term"})``.

    ``config`` is a RulesConfig (its ``reward`` section is used); ``infractions`` the list
    returned by :meth:`InfractionMonitor.step` at this step.
    """
    c = config.reward
    v = float(ego.speed)
    r_route = c.route_penalty if projection.deviation >= c.route_deviation_m else 0.0
    halted = v <= c.halt_speed_mps
    if c.halt_requires_assigned:
        halted = halted and v_assigned > c.halt_assigned_min_mps
    r_halt = c.halt_penalty if halted else 0.0
    r_vel = 1.0 - abs(v - float(v_assigned)) / max(float(v_max), 1e-6)
    r_pos = -c.position_coef * float(projection.distance)
    dh = float((ego.yaw - projection.heading + np.pi) % (2 * np.pi) - np.pi)
    r_hd = -c.heading_coef * abs(dh)
    r_act = c.action_penalty if abs(float(steer) - float(prev_steer)) > c.action_threshold else 0.0
    terminal = any(getattr(i, "kind", i) not in _NOT_TERMINAL_PENALISED for i in infractions)
    r_term = c.terminal_penalty if terminal else 0.0
    terms = {"r_route": float(r_route), "r_halt": float(r_halt), "r_vel": float(r_vel),
             "r_pos": float(r_pos), "r_hd": float(r_hd), "r_act": float(r_act),
             "r_term": float(r_term)}
    return float(sum(terms.values())), terms
