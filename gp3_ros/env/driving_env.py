"""The gymnasium environment around :class:`gp3_ros.world.world.DrivingWorld`.

Action: ``Box([-1, -1], [1, 1])`` = the paper's ``[acc, steer]`` (acc > 0 throttle, < 0 brake;
steer +1 = full right).

Observation:
- with an observation builder (``observation_builder=`` an ``ObservationBuilder``, or ``"default"``
  to make one for the env's town with ``make_observation_builder``): the GP3Net observation
  ``{"bev": uint8 (C, H, W), "measurements": float32 (5,)}``;
- without one: ``{"measurements": float32 (5,)}`` = [throttle, brake, steer, vx, vy] and the full
  :class:`WorldState` in ``info["state"]`` (always there, in both cases).

Reward and termination come from the world (the paper's reward, every infraction terminates,
``max_episode_steps`` truncates); arriving at the route end starts the next route and the episode
goes on (``info["routes_completed"]``). ``reset(seed=...)`` fixes the episode exactly (same seed,
same trajectory); ``reset()`` without a seed continues the env's own seed sequence.

libsumo: one DrivingEnv per process (see :mod:`gp3_ros.env.vector_env` for many).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gp3_ros.world.world import DrivingWorld, WorldConfig, load_world_config


#: [throttle, brake, steer, vx, vy]: controls in their ranges, body velocities within +-100 m/s.
MEASUREMENTS_SPACE = spaces.Box(np.array([0.0, 0.0, -1.0, -100.0, -100.0], np.float32),
                                np.array([1.0, 1.0, 1.0, 100.0, 100.0], np.float32), (5,),
                                np.float32)


def measurements(state) -> np.ndarray:
    """O_m = [throttle, brake, steer, vx, vy] of the ego (float32)."""
    e = state.ego
    return np.array([e.throttle, e.brake, e.steer, e.vx, e.vy], dtype=np.float32)


class DrivingEnv(gym.Env):
    metadata = {"render_modes": [], "render_fps": 10}

    def __init__(self, town: Any = None, density: str = "regular", seed: int = 0,
                 config: WorldConfig | str | Path | None = None, ego_driver: str = "policy",
                 observation_builder: Any = None, rules_config: Any = None,
                 state_in_info: bool = True) -> None:
        super().__init__()
        cfg = config if isinstance(config, WorldConfig) else load_world_config(config)
        self.world = DrivingWorld(cfg, town, density, seed, ego_driver=ego_driver,
                                  rules_config=rules_config)
        self._seed = int(seed)
        self._episodes = 0
        self.state_in_info = state_in_info
        if isinstance(observation_builder, str):
            if observation_builder != "default":
                raise ValueError(f"observation_builder = {observation_builder!r}: pass a builder "
                                 "object or 'default'")
            from gp3_ros.observation.builder import make_observation_builder

            observation_builder = make_observation_builder(self.world.town.net_path)
        self.builder = observation_builder
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        if self.builder is not None:
            self.observation_space = self.builder.observation_space()
        else:
            self.observation_space = spaces.Dict({"measurements": MEASUREMENTS_SPACE})

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = self._seed + self._episodes
        self._episodes += 1
        state = self.world.reset(seed=int(seed))
        if self.builder is not None:
            self.builder.reset()
            self.builder.update(state)
        info = {"episode_seed": int(seed), "routes_completed": 0, "town": self.world.town.name}
        if self.state_in_info:
            info["state"] = state
        return self._obs(state), info

    def step(self, action):
        r = self.world.step(np.asarray(action, dtype=np.float64))
        if self.builder is not None:
            self.builder.update(r.state)
        info = dict(r.info)
        info["town"] = self.world.town.name
        if self.state_in_info:
            info["state"] = r.state
        else:  # crossing a process boundary: keep the info small and plain
            info.pop("route_logs", None)
            info.pop("lane", None)
        info["terms"] = r.terms
        info["infractions"] = [i.to_dict() for i in r.infractions]
        return self._obs(r.state), float(r.reward), bool(r.terminated), bool(r.truncated), info

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ helpers
    def _obs(self, state) -> dict[str, np.ndarray]:
        if self.builder is not None:
            return self.builder.build().as_dict()
        return {"measurements": measurements(state)}
