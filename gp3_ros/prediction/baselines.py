"""Constant-velocity and constant-acceleration predictors.

Constant velocity is the reference every learned predictor is compared against, and the fallback
of the observation pipeline when no learned model is loaded. Velocity and acceleration come from
backward differences of the observed positions only (no future leakage). Agents with a single
observed position are predicted to stand still.

Uncertainty: ``sigma_k = sigma0 + sigma_growth * k * dt`` (metres) for step k = 1..T, a simple
linearly growing isotropic std documented in ``config/predictor.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gp3_ros.core.config import param
from gp3_ros.prediction.interface import AgentHistories, PredictedTrajectories


@dataclass
class KinematicBaselineConfig:
    horizon: int = param(7, "prediction steps of dt (7 x 0.4 s = 2.8 s)", lo=1, hi=50)
    sigma0: float = param(0.3, "position std at the first predicted step offset (m)", lo=0.0, hi=10.0)
    sigma_growth: float = param(0.6, "growth of the position std per second of horizon (m/s)",
                                lo=0.0, hi=20.0)


def _backward_velocity(h: AgentHistories) -> np.ndarray:
    """(N, 2) velocity from the last two valid positions; zero where only one is valid."""
    v = (h.xy[:, -1] - h.xy[:, -2]) / h.dt if h.xy.shape[1] >= 2 else np.zeros((len(h), 2))
    if h.xy.shape[1] >= 2:
        v[~h.valid[:, -2]] = 0.0
    return v


class ConstantVelocityPredictor:
    name = "constant_velocity"

    def __init__(self, config: KinematicBaselineConfig | None = None):
        self.config = config or KinematicBaselineConfig()
        self.horizon = self.config.horizon

    def _sigma(self, n: int, dt: float) -> np.ndarray:
        k = np.arange(1, self.horizon + 1)
        return np.broadcast_to(self.config.sigma0 + self.config.sigma_growth * k * dt,
                               (n, self.horizon)).copy()

    def predict(self, histories: AgentHistories) -> PredictedTrajectories:
        h = histories
        k = np.arange(1, self.horizon + 1)[None, :, None] * h.dt
        v = _backward_velocity(h)
        xy = h.xy[:, -1][:, None, :] + v[:, None, :] * k
        return PredictedTrajectories(h.ids.copy(), h.agent_class.copy(), xy,
                                     self._sigma(len(h), h.dt), h.dt)


class ConstantAccelerationPredictor(ConstantVelocityPredictor):
    name = "constant_acceleration"

    def predict(self, histories: AgentHistories) -> PredictedTrajectories:
        h = histories
        n = len(h)
        v = _backward_velocity(h)
        a = np.zeros((n, 2))
        if h.xy.shape[1] >= 3:
            v_prev = (h.xy[:, -2] - h.xy[:, -3]) / h.dt
            ok = h.valid[:, -3]
            a[ok] = (v[ok] - v_prev[ok]) / h.dt
        t = np.arange(1, self.horizon + 1)[None, :, None] * h.dt
        xy = h.xy[:, -1][:, None, :] + v[:, None, :] * t + 0.5 * a[:, None, :] * t ** 2
        return PredictedTrajectories(h.ids.copy(), h.agent_class.copy(), xy,
                                     self._sigma(n, h.dt), h.dt)


class NoPrediction:
    """A predictor that predicts nobody: O_f is left empty (the no-prediction ablation,
    prediction mode ``none``)."""

    name = "none"

    def __init__(self, horizon: int = 7, dt: float = 0.4) -> None:
        self.horizon = int(horizon)
        self.dt = float(dt)

    def predict(self, histories: AgentHistories) -> PredictedTrajectories:
        return PredictedTrajectories.empty(self.horizon, self.dt)
