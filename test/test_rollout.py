"""The training collector on a gymnasium SameStep vector env (a tiny env, no SUMO)."""

import numpy as np

import gymnasium as gym
from gymnasium.vector import SyncVectorEnv
from gymnasium.vector import AutoresetMode

from gp3_ros.training.rollout import VectorCollector, derived_seeds, final_info_at, summarize_episodes


class _Toy(gym.Env):
    observation_space = gym.spaces.Dict({"bev": gym.spaces.Box(0, 255, (1, 2, 2), np.uint8),
                                         "measurements": gym.spaces.Box(-1, 1, (5,), np.float32)})
    action_space = gym.spaces.Box(-1, 1, (2,), np.float32)

    def __init__(self, length):
        self.length = length
        self.t = 0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {"town": "toy"}

    def _obs(self):
        return {"bev": np.full((1, 2, 2), self.t, np.uint8),
                "measurements": np.full(5, self.t / 10, np.float32)}

    def step(self, action):
        self.t += 1
        done = self.t >= self.length
        info = {"expert_action": np.array([0.5, -0.5], np.float32), "town": "toy",
                "terms": {"r_vel": 1.0}, "routes_completed": 2, "route_progress": 0.25,
                "infractions": [{"kind": "red_light"}] if done else []}
        return self._obs(), 1.0, done, False, info


def test_collector_episodes_labels_and_final_obs():
    envs = SyncVectorEnv([lambda: _Toy(3), lambda: _Toy(5)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    c = VectorCollector(envs, 2)
    c.reset([1, 2])
    assert np.isnan(c.labels).all() and c.episode_start.tolist() == [1.0, 1.0]
    eps = []
    for t in range(5):
        out = c.step(np.zeros((2, 2)))
        eps += out.episodes
        if t == 2:  # worker 0 ended: its final obs is step 3's, the returned one a reset
            assert out.terminated.tolist() == [True, False]
            assert out.final_obs[0]["bev"][0, 0, 0] == 3 and out.obs["bev"][0, 0, 0, 0] == 0
            assert np.isnan(out.labels[0]).all() and out.labels[1].tolist() == [0.5, -0.5]
            assert c.episode_start.tolist() == [1.0, 0.0]
    assert [(e.length, e.ret, e.end, e.routes_completed) for e in eps] == [
        (3, 3.0, "red_light", 2), (5, 5.0, "red_light", 2)]
    s = summarize_episodes(eps)
    assert s["end_red_light"] == 1.0 and s["route_progress"] == 0.25
    assert c.env_steps == 10


def test_final_info_nested_dicts():
    infos = {"final_info": {"terms": {"a": np.array([1.0, 2.0]), "_a": np.array([True, True])},
                            "_terms": np.array([True, True]), "x": np.array([3, 4]),
                            "_x": np.array([False, True])},
             "_final_info": np.array([True, True])}
    assert final_info_at(infos, 0) == {"terms": {"a": 1.0}}
    assert final_info_at(infos, 1) == {"terms": {"a": 2.0}, "x": 4}


def test_derived_seeds_distinct_and_reproducible():
    a = derived_seeds(0, 1, 5, 4)
    assert a == derived_seeds(0, 1, 5, 4) and len(set(a)) == 4
    assert a != derived_seeds(0, 1, 6, 4) and a != derived_seeds(1, 1, 5, 4)
