"""Stepping the vector env for training: the current observation, episode statistics, the
truncation bootstrap and the expert's labels, shared by the DAgger and PPO loops.

The env runs in gymnasium's ``SameStep`` autoreset mode: when a worker's episode ends, ``step``
returns the first observation of its next episode and the final one in ``info["final_obs"]``.
Each collection phase starts every worker from a seed derived from (run seed, phase, index), so a
run resumed from a checkpoint collects exactly what an uninterrupted run would have.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

#: end reasons counted in the training curves (infraction kinds of gp3_ros.rules)
INFRACTION_KINDS = ("collision_vehicle", "collision_pedestrian", "collision_layout", "red_light",
                    "stop_sign", "route_deviation", "wrong_way", "blocked")


def derived_seeds(run_seed: int, phase: int, index: int, n: int) -> list[int]:
    """``n`` worker seeds for collection phase (``phase``, ``index``): distinct, reproducible."""
    ss = np.random.SeedSequence([int(run_seed), int(phase), int(index)])
    return [int(s) for s in ss.generate_state(n, np.uint32) % (2**31 - 1)]


def _at(infos: dict, key: str, i: int) -> Any:
    """``infos[key][i]`` of a batched gymnasium info dict, or None where worker i has no value."""
    if key not in infos:
        return None
    mask = infos.get("_" + key)
    if mask is not None and not bool(mask[i]):
        return None
    value = infos[key]
    if isinstance(value, dict):  # a nested info dict is batched key by key as well
        return {k: v for k in value if not k.startswith("_")
                for v in [_at(value, k, i)] if v is not None}
    return value[i]


@dataclass
class EpisodeStats:
    """One finished training episode (a curve point)."""

    ret: float
    length: int
    town: str
    routes_completed: int
    route_progress: float
    end: str  # an infraction kind, "truncated"

    def as_dict(self) -> dict[str, Any]:
        return {"return": self.ret, "length": self.length, "town": self.town,
                "routes_completed": self.routes_completed, "route_progress": self.route_progress,
                "end": self.end}


@dataclass
class StepOut:
    obs: dict  # the next observation batch (reset ones for finished workers)
    reward: np.ndarray  # (N,)
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool
    final_obs: list  # per worker: the episode's last observation when it ended, else None
    labels: np.ndarray  # (N, 2): the expert's action for ``obs`` (NaN where none)
    episodes: list = field(default_factory=list)  # EpisodeStats finished in this step


class VectorCollector:
    def __init__(self, envs, n_envs: int) -> None:
        self.envs = envs
        self.n = int(n_envs)
        self.obs: dict | None = None
        self.labels = np.full((self.n, 2), np.nan, np.float32)
        self.episode_start = np.ones(self.n, np.float32)
        self._ret = np.zeros(self.n)
        self._len = np.zeros(self.n, np.int64)
        self.env_steps = 0
        self.busy_s = 0.0  # wall time inside envs.step

    def reset(self, seeds: list[int]) -> dict:
        obs, _ = self.envs.reset(seed=list(seeds))
        self.obs = obs
        self.labels[:] = np.nan
        self.episode_start[:] = 1.0
        self._ret[:] = 0.0
        self._len[:] = 0
        return obs

    def step(self, actions: np.ndarray) -> StepOut:
        t0 = time.perf_counter()
        obs, reward, term, trunc, infos = self.envs.step(np.asarray(actions, np.float32))
        self.busy_s += time.perf_counter() - t0
        self.env_steps += self.n
        reward = np.asarray(reward, np.float32)
        term, trunc = np.asarray(term, bool), np.asarray(trunc, bool)
        labels = np.full((self.n, 2), np.nan, np.float32)
        final_obs: list = [None] * self.n
        episodes = []
        self._ret += reward
        self._len += 1
        for i in range(self.n):
            lab = _at(infos, "expert_action", i)
            if lab is not None:
                labels[i] = lab
            if term[i] or trunc[i]:
                final_obs[i] = _at(infos, "final_obs", i)
                fin = final_info_at(infos, i)
                kinds = [d.get("kind", "") for d in (fin.get("infractions") or [])]
                episodes.append(EpisodeStats(
                    float(self._ret[i]), int(self._len[i]), str(fin.get("town", "")),
                    int(fin.get("routes_completed", 0)), float(fin.get("route_progress", 0.0)),
                    kinds[0] if kinds else "truncated"))
                self._ret[i] = 0.0
                self._len[i] = 0
        self.episode_start = (term | trunc).astype(np.float32)
        self.obs = obs
        self.labels = labels
        return StepOut(obs, reward, term, trunc, final_obs, labels, episodes)


def final_info_at(infos: dict, i: int) -> dict:
    """Worker ``i``'s final info as a plain dict (gymnasium batches ``final_info`` by key)."""
    fin = infos.get("final_info")
    if not isinstance(fin, dict) or not bool(infos.get("_final_info", [False] * (i + 1))[i]):
        return {}
    return {k: v for k in fin if not k.startswith("_")
            for v in [_at(fin, k, i)] if v is not None}


def summarize_episodes(episodes: list[EpisodeStats]) -> dict[str, float]:
    """Curve figures of finished episodes: return, length, route progress, ends by kind (rates)."""
    if not episodes:
        return {}
    n = len(episodes)
    out = {"episode_return": float(np.mean([e.ret for e in episodes])),
           "episode_length": float(np.mean([e.length for e in episodes])),
           "route_progress": float(np.mean([e.route_progress for e in episodes])),
           "routes_completed": float(np.mean([e.routes_completed for e in episodes])),
           "episodes": float(n)}
    for k in INFRACTION_KINDS + ("truncated",):
        out[f"end_{k}"] = sum(e.end == k for e in episodes) / n
    return out
