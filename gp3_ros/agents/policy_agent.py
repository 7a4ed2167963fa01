"""The learned GP3Net agents (``gp3``, ``gp3-no-prediction``, ``gp3-cv``, ``imitation``).

A :class:`PolicyAgent` owns its observation builder, made for the town it drives in with the O_f
its model was trained with (``LoadedPolicy.prediction``) and the model's own observation config,
so every caller (``gp3 drive``, the evaluation suites, the planner node's offline twin) sees
exactly what the trainer's env produced: ``builder.update(state)`` every step, then the model's
deterministic action on ``(bev, measurements(state.ego))`` (O_m, the one definition in
:mod:`gp3_ros.observation.measurements`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gp3_ros.observation.measurements import measurements
from gp3_ros.policy import LoadedPolicy, load_policy
from gp3_ros.policy.observation import make_policy_builder


class PolicyAgent:
    ego_driver = "policy"

    def __init__(self, policy: LoadedPolicy, builder, name: str = "gp3") -> None:
        self.policy = policy
        self.builder = builder
        self.name = name
        self.last_observation = None

    @classmethod
    def for_world(cls, name: str, world, checkpoint: str | Path | None = None) -> "PolicyAgent":
        """The shipped model of ``name`` (or ``checkpoint``) for the town ``world`` drives in."""
        lp = load_policy(checkpoint if checkpoint is not None else name)
        builder = make_policy_builder(world.town.net_path, lp.prediction, lp.observation_config)
        return cls(lp, builder, name)

    def reset(self, state) -> None:
        """A new episode: forget the past frames (``act`` records ``state`` itself)."""
        self.builder.reset()
        self.last_observation = None

    def act(self, state, info: dict | None = None) -> np.ndarray:
        self.builder.update(state)
        obs = self.builder.build()
        self.last_observation = obs
        return self.policy.act(obs.bev, measurements(state.ego))
