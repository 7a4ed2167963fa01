"""Gymnasium environments: :class:`DrivingEnv` (one world) and :func:`make_vector_env` (one SUMO
per worker process).

``gymnasium.make("gp3_ros/Driving-v0", town=..., density=..., observation_builder="default")``
works once ``gp3_ros.env`` is imported, or without any import as
``gymnasium.make("gp3_ros.env:gp3_ros/Driving-v0")`` (gymnasium 1.x's module prefix). The package
also declares the ``gymnasium.envs`` entry point (:func:`register_envs`) for gymnasium versions
that load plugins (0.26-0.29; 1.x dropped plugin loading). The registered episode limit is the
world's ``max_episode_steps`` (config/world.yaml).
"""

import gymnasium as gym

from gp3_ros.env.driving_env import MEASUREMENTS_SPACE, DrivingEnv, measurements
from gp3_ros.env.vector_env import make_vector_env
from gp3_ros.world.world import load_world_config

ENV_ID = "gp3_ros/Driving-v0"


def register_envs() -> None:
    """Register ``gp3_ros/Driving-v0`` with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="gp3_ros.env.driving_env:DrivingEnv",
                     max_episode_steps=load_world_config().max_episode_steps)


register_envs()

__all__ = ["ENV_ID", "MEASUREMENTS_SPACE", "DrivingEnv", "measurements", "make_vector_env",
           "register_envs"]
