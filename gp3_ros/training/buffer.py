"""Rollout storage for PPO: preallocated, uint8 observations, float conversion per minibatch.

One observation is 774 KB (21 x 192 x 192 uint8, stored (H, W, C): the network's layout), so the
buffer is allocated once per run and never copied or converted as a whole: minibatches are
gathered by index and turned into float inside the network (docs/policy.md, memory). With a
frozen encoder the buffer keeps the encoder's output instead (``feature_dim`` floats a state,
1 KB): the update never sees an image.
"""

from __future__ import annotations

import numpy as np

from gp3_ros.training.transfer import host_array


class RolloutBuffer:
    """``T`` steps of ``N`` workers. ``episode_starts[t, i]`` = obs ``t`` of worker ``i`` is the
    first of an episode (CleanRL's ``dones``)."""

    def __init__(self, steps: int, n_envs: int, bev_shape: tuple[int, int, int] | None = None,
                 feature_dim: int | None = None, device=None) -> None:
        if (bev_shape is None) == (feature_dim is None):
            raise ValueError("a rollout buffer stores either observations (bev_shape) or "
                             "encoder features (feature_dim)")
        T, N = int(steps), int(n_envs)
        self.steps, self.n_envs = T, N
        # pinned on a CUDA run, for its non-blocking copies (gp3_ros.training.transfer)
        self.bev = None if bev_shape is None else (
            np.zeros((T, N) + tuple(bev_shape), np.uint8) if device is None
            else host_array((T, N) + tuple(bev_shape), np.uint8, device))
        self.features = (None if feature_dim is None
                         else np.zeros((T, N, int(feature_dim)), np.float32))
        #: True when the rollout was collected with weights older than the learner's (overlapped
        #: collection): the update then corrects for the lag (gp3_ros.training.ppo)
        self.lagged = False
        self.measurements = np.zeros((T, N, 5), np.float32)
        self.actions = np.zeros((T, N, 2), np.float32)
        self.log_probs = np.zeros((T, N), np.float32)
        self.values = np.zeros((T, N), np.float32)
        self.rewards = np.zeros((T, N), np.float32)
        self.episode_starts = np.zeros((T, N), np.float32)
        self.advantages = np.zeros((T, N), np.float32)
        self.returns = np.zeros((T, N), np.float32)
        #: the expert's action at each state (NaN where there is none: the env has no expert,
        #: or the state is a reset); the optional imitation term of the update uses it
        self.expert_actions = np.full((T, N, 2), np.nan, np.float32)

    def add(self, t: int, obs: dict, episode_start: np.ndarray, action: np.ndarray,
            log_prob: np.ndarray, value: np.ndarray, expert_action: np.ndarray | None = None,
            features: np.ndarray | None = None) -> None:
        self.expert_actions[t] = np.nan if expert_action is None else expert_action
        if self.bev is not None:
            self.bev[t] = obs["bev"]
        else:
            self.features[t] = features
        self.measurements[t] = obs["measurements"]
        self.episode_starts[t] = episode_start
        self.actions[t] = action
        self.log_probs[t] = log_prob
        self.values[t] = value

    def flat(self, name: str) -> np.ndarray:
        """A (T*N, ...) view of one field (no copy)."""
        a = getattr(self, name)
        return a.reshape((self.steps * self.n_envs,) + a.shape[2:])


def compute_gae(rewards: np.ndarray, values: np.ndarray, episode_starts: np.ndarray,
                next_value: np.ndarray, next_episode_start: np.ndarray, gamma: float,
                gae_lambda: float) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimation over (T, N) arrays (Schulman et al. 2016).

    ``episode_starts[t]`` = obs t begins an episode, so no value flows back across it;
    ``next_value`` / ``next_episode_start`` describe the observation after the last step.
    Truncated episodes are bootstrapped by the caller (their reward includes gamma * V(final obs)).
    Returns (advantages, returns = advantages + values)."""
    T = rewards.shape[0]
    adv = np.zeros_like(rewards, dtype=np.float32)
    last = np.zeros(rewards.shape[1], np.float32)
    for t in reversed(range(T)):
        if t == T - 1:
            nonterminal = 1.0 - next_episode_start
            next_v = next_value
        else:
            nonterminal = 1.0 - episode_starts[t + 1]
            next_v = values[t + 1]
        delta = rewards[t] + gamma * next_v * nonterminal - values[t]
        last = delta + gamma * gae_lambda * nonterminal * last
        adv[t] = last
    return adv, adv + values
