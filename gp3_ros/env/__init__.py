"""Gymnasium environments: :class:`DrivingEnv` (one world) and :func:`make_vector_env` (one SUMO
per worker process). ``gymnasium.make("gp3_ros/Driving-v0", town=..., density=...)`` works too."""

from gp3_ros.env.driving_env import DrivingEnv, measurements
from gp3_ros.env.vector_env import make_vector_env

try:
    import gymnasium as _gym

    if "gp3_ros/Driving-v0" not in _gym.registry:
        _gym.register(id="gp3_ros/Driving-v0", entry_point="gp3_ros.env.driving_env:DrivingEnv")
except Exception:  # pragma: no cover - registration is a convenience only
    pass

__all__ = ["DrivingEnv", "measurements", "make_vector_env"]
