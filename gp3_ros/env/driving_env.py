"""The gymnasium environment around :class:`gp3_ros.world.world.DrivingWorld`.

Action: ``Box([-1, -1], [1, 1])`` = the paper's ``[acc, steer]`` (acc > 0 throttle, < 0 brake;
steer +1 = full right).

Observation (``measurements`` is the same bounded box in both modes):
- with an observation builder (``observation_builder=`` an ``ObservationBuilder``, or ``"default"``
  to make one for the env's town, with O_f from ``prediction``: ``"cv"`` constant velocity,
  ``"graph"`` the learned graph predictor, ``"none"`` empty O_f; see
  :mod:`gp3_ros.policy.observation`): the GP3Net observation
  ``{"bev": uint8 (C, H, W), "measurements": float32 (5,)}``; with ``bev_layout="hwc"`` the BEV
  comes as (H, W, C), the policy network's layout (the trainer's: converted once, in the worker
  that renders it, and stored and moved in that layout; :func:`gp3_ros.policy.network.network_layout`);
- without one: ``{"measurements": float32 (5,)}`` = [throttle, brake, steer, vx, vy].

``state_in_info=True`` also puts the full :class:`WorldState` in ``info["state"]`` (off by
default: gymnasium's checker compares infos with ``==``, which arrays do not support; the state is
always at ``env.world.state``). ``expert="follower"`` puts the privileged expert's action for the
current state in ``info["expert_action"]`` after every step (DAgger labels: the expert is asked
at every state, whoever drives; none at reset, before the world has a v_assigned). ``render_mode="rgb_array"``: ``render()`` gives the BEV colour composite (uint8
(H, W, 3)).

Reward and termination come from the world (the paper's reward, every infraction terminates,
``max_episode_steps`` truncates); arriving at the route end starts the next route and the episode
goes on (``info["routes_completed"]``). ``reset(seed=...)`` fixes the episode exactly (same seed,
same trajectory); ``reset()`` without a seed continues the env's own seed sequence (the last
explicit seed + 1, + 2, ...: a vector env's auto-resets depend only on the seeds it was given).

libsumo: one DrivingEnv per process (see :mod:`gp3_ros.env.vector_env` for many).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from gp3_ros.agents.autopilot import RouteFollowerAgent
from gp3_ros.core.errors import InputError
from gp3_ros.observation.measurements import MEASUREMENTS_SPACE, measurements  # noqa: F401
from gp3_ros.policy.layout import network_layout
from gp3_ros.policy.observation import make_policy_builder
from gp3_ros.world.world import DrivingWorld, WorldConfig, load_world_config
from gp3_ros.observation.render import composite

EXPERTS = ("follower",)
BEV_LAYOUTS = ("chw", "hwc")


class DrivingEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, town: Any = None, density: str = "regular", seed: int = 0,
                 config: WorldConfig | str | Path | None = None, ego_driver: str = "policy",
                 observation_builder: Any = None, rules_config: Any = None,
                 state_in_info: bool = False, prediction: str = "cv",
                 expert: str | None = None, render_mode: str | None = None,
                 bev_layout: str = "chw") -> None:
        super().__init__()
        if bev_layout not in BEV_LAYOUTS:
            raise InputError(f"bev_layout = {bev_layout!r} must be one of {BEV_LAYOUTS}")
        self.bev_layout = bev_layout
        if render_mode not in (None, "rgb_array"):
            raise InputError(f"render_mode = {render_mode!r} must be None or 'rgb_array'")
        if expert not in (None,) + EXPERTS:
            raise InputError(f"expert = {expert!r} must be None or one of {EXPERTS}")
        cfg = config if isinstance(config, WorldConfig) else load_world_config(config)
        self.world = DrivingWorld(cfg, town, density, seed, ego_driver=ego_driver,
                                  rules_config=rules_config)
        self._seed = int(seed)
        self._episodes = 0
        self.state_in_info = state_in_info
        self.render_mode = render_mode
        self.prediction = prediction
        if isinstance(observation_builder, str):
            if observation_builder != "default":
                raise InputError(f"observation_builder = {observation_builder!r}: pass a builder "
                                 "object or 'default'")
            observation_builder = make_policy_builder(self.world.town.net_path, prediction)
        self.builder = observation_builder
        if render_mode == "rgb_array" and self.builder is None:
            self._render_builder = make_policy_builder(self.world.town.net_path, "none")
        else:
            self._render_builder = None
        self._expert = None
        if expert == "follower":
            self._expert = RouteFollowerAgent(self.world)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        if self.builder is not None:
            bev = self.builder.observation_space()["bev"]
            if bev_layout == "hwc":
                c, h, w = bev.shape
                bev = spaces.Box(0, 255, (h, w, c), np.uint8)
            self.observation_space = spaces.Dict({"bev": bev, "measurements": MEASUREMENTS_SPACE})
        else:
            self.observation_space = spaces.Dict({"measurements": MEASUREMENTS_SPACE})
        self._last_obs: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = self._seed + self._episodes
        else:  # an explicit seed restarts the sequence: later resets use seed + 1, seed + 2, ...
            self._seed, self._episodes = int(seed), 0
        self._episodes += 1
        state = self.world.reset(seed=int(seed))
        for b in (self.builder, self._render_builder):
            if b is not None:
                b.reset()
                b.update(state)
        info = {"episode_seed": int(seed), "routes_completed": 0, "town": self.world.town.name}
        if self._expert is not None:  # no label at reset: v_assigned comes with the first step
            self._expert.reset(state)
        if self.state_in_info:
            info["state"] = state
        return self._obs(state), info

    def step(self, action):
        r = self.world.step(np.asarray(action, dtype=np.float64))
        for b in (self.builder, self._render_builder):
            if b is not None:
                b.update(r.state)
        info = dict(r.info)
        info["town"] = self.world.town.name
        if self.state_in_info:
            info["state"] = r.state
        else:  # crossing a process boundary: keep the info small and plain
            info.pop("route_logs", None)
            info.pop("lane", None)
        info["terms"] = r.terms
        info["infractions"] = [i.to_dict() for i in r.infractions]
        if self._expert is not None:
            info["expert_action"] = self._expert_action(r.state, info)
        return self._obs(r.state), float(r.reward), bool(r.terminated), bool(r.truncated), info

    def render(self):
        """``rgb_array``: the BEV colour composite of the current observation, uint8 (H, W, 3)."""
        if self.render_mode != "rgb_array":
            return None

        b = self.builder if self.builder is not None else self._render_builder
        if b is None or b._state is None:
            return None
        obs = b.build() if self._last_obs is None or "bev" not in self._last_obs else None
        bev = obs.bev if obs is not None else self._last_obs["bev"]
        if obs is None and self.bev_layout == "hwc":
            bev = np.moveaxis(bev, -1, 0)
        p = b.config.past
        lv = {"green": p.green_value, "yellow": p.yellow_value, "red": p.red_value}
        if not p.stop_signs_channel:
            lv["stop_sign"] = p.stop_sign_value
        img = composite(bev, b.channels, b.geom, lv)
        return (np.clip(img, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ helpers
    def _expert_action(self, state, info: dict) -> np.ndarray:
        return np.asarray(self._expert.act(state, info), np.float32)

    def _obs(self, state) -> dict[str, np.ndarray]:
        if self.builder is not None:
            o = self.builder.build()
            bev = o.bev if self.bev_layout == "chw" else network_layout(o.bev)
            out = {"bev": bev, "measurements": measurements(state.ego)}
        else:
            out = {"measurements": measurements(state.ego)}
        self._last_obs = out
        return out
