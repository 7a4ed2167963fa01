"""O_m, the measurement vector: the one definition the env, the observation builder, the policy
agent and the planner node all call.

``[throttle, brake, steer, vx, vy]`` of the ego, float32, clipped to :data:`MEASUREMENTS_SPACE`
(controls in their ranges, body velocities within +-100 m/s). Clipped because the trained policies
saw the env's clipped vector in every PPO and DAgger step; in range (always, in practice) clipping
changes nothing.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from gp3_ros.core.state import EgoState

MEASUREMENT_NAMES = ["throttle", "brake", "steer", "vx", "vy"]

#: [throttle, brake, steer, vx, vy]: controls in their ranges, body velocities within +-100 m/s.
MEASUREMENTS_SPACE = spaces.Box(np.array([0.0, 0.0, -1.0, -100.0, -100.0], np.float32),
                                np.array([1.0, 1.0, 1.0, 100.0, 100.0], np.float32), (5,),
                                np.float32)


def measurements(ego: EgoState) -> np.ndarray:
    """O_m = [throttle, brake, steer, vx, vy] of ``ego`` (float32 (5,), clipped to the space)."""
    m = np.array([ego.throttle, ego.brake, ego.steer, ego.vx, ego.vy], dtype=np.float32)
    return np.clip(m, MEASUREMENTS_SPACE.low, MEASUREMENTS_SPACE.high)
