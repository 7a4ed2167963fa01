"""The prediction interface between whoever predicts and the future-mask generator.

Input: :class:`AgentHistories`, the last H positions of each agent sampled every ``dt`` seconds
(0.4 s: every 4th simulation step), index -1 = now. Output: :class:`PredictedTrajectories`, per
agent the most likely future positions for T steps of ``dt`` and an isotropic standard deviation
per step, optionally several modes with probabilities, and each agent's position at the
prediction time (``origin_xy``). Positions are in the world frame (metres).

Any predictor (constant velocity, the graph model, a ROS topic replayed from a bag) produces this;
the future-mask generator consumes it and does not care who made it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gp3_ros.core.errors import InputError


@dataclass
class AgentHistories:
    """Observed past of N agents: ``xy[:, -1]`` is now, ``xy[:, -1 - k]`` is ``k * dt`` ago."""

    ids: np.ndarray  # (N,) int64
    agent_class: np.ndarray  # (N,) uint8: VEHICLE / PEDESTRIAN
    xy: np.ndarray  # (N, H, 2) float64, world frame; undefined where not valid
    valid: np.ndarray  # (N, H) bool; valid[:, -1] is True for every agent present now
    dt: float = 0.4

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def select(self, mask: np.ndarray) -> "AgentHistories":
        return AgentHistories(self.ids[mask], self.agent_class[mask], self.xy[mask],
                              self.valid[mask], self.dt)

    def check(self) -> "AgentHistories":
        n = len(self)
        if self.xy.ndim != 3 or self.xy.shape[0] != n or self.xy.shape[2] != 2:
            raise InputError(f"AgentHistories.xy has shape {self.xy.shape}, expected ({n}, H, 2)")
        if self.valid.shape != self.xy.shape[:2]:
            raise InputError(f"AgentHistories.valid has shape {self.valid.shape}, "
                             f"expected {self.xy.shape[:2]}")
        return self


@dataclass
class PredictedTrajectories:
    """Predicted futures of N agents, ``T`` steps of ``dt`` seconds starting one step after now."""

    ids: np.ndarray  # (N,) int64
    agent_class: np.ndarray  # (N,) uint8
    xy: np.ndarray  # (N, T, 2) float64, most likely positions, world frame
    sigma: np.ndarray  # (N, T) float64, isotropic position std (m) of the most likely mode
    dt: float = 0.4
    mode_xy: np.ndarray | None = None  # (N, M, T, 2) optional modes
    mode_sigma: np.ndarray | None = None  # (N, M, T)
    mode_prob: np.ndarray | None = None  # (N, M), rows sum to 1
    #: (N, 2) each agent's position at the prediction time (the trajectory's time-0 point), set
    #: by the PredictionRouter; used to interpolate between predictions (prediction/cadence.py)
    origin_xy: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def horizon(self) -> int:
        return int(self.xy.shape[1])

    @staticmethod
    def empty(horizon: int = 7, dt: float = 0.4) -> "PredictedTrajectories":
        return PredictedTrajectories(np.zeros(0, np.int64), np.zeros(0, np.uint8),
                                     np.zeros((0, horizon, 2)), np.zeros((0, horizon)), dt)

    def check(self) -> "PredictedTrajectories":
        n = len(self)
        if self.xy.ndim != 3 or self.xy.shape[0] != n or self.xy.shape[2] != 2:
            raise InputError(f"PredictedTrajectories.xy has shape {self.xy.shape}, "
                             f"expected ({n}, T, 2)")
        if self.sigma.shape != self.xy.shape[:2]:
            raise InputError(f"PredictedTrajectories.sigma has shape {self.sigma.shape}, "
                             f"expected {self.xy.shape[:2]}")
        if np.any(~np.isfinite(self.sigma)) or np.any(self.sigma < 0):
            raise InputError("PredictedTrajectories.sigma must be finite and >= 0")
        if self.origin_xy is not None and self.origin_xy.shape != (n, 2):
            raise InputError(f"PredictedTrajectories.origin_xy has shape {self.origin_xy.shape}, "
                             f"expected ({n}, 2)")
        if self.mode_prob is not None:
            if self.mode_xy is None or self.mode_xy.shape[:1] != (n,):
                raise InputError("PredictedTrajectories.mode_prob given without matching mode_xy")
        return self


class Predictor(Protocol):
    """Anything that maps observed histories to predicted trajectories."""

    horizon: int

    def predict(self, histories: AgentHistories) -> PredictedTrajectories:
        ...
