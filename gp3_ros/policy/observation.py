"""The observation a policy drives from, for each O_f choice (``prediction``):

- ``graph``: the learned graph predictor (shipped weights) makes O_f: GP3Net;
- ``cv``: constant-velocity predictions (the ablation ``gp3-cv``);
- ``none``: no prediction module: the O_f channels stay zero (the ablation
  ``gp3-no-prediction``; the network is the same, so every other setting is equal).

The trainer, the policy agent and the planner node all make their builder here.
"""

from __future__ import annotations

from typing import Any

from gp3_ros.core.errors import InputError
from gp3_ros.policy.checkpoint import PREDICTION_MODES
from gp3_ros.prediction.interface import AgentHistories, PredictedTrajectories


class NoPrediction:
    """A predictor that predicts nobody: O_f is left empty (the no-prediction ablation)."""

    def __init__(self, horizon: int = 7, dt: float = 0.4) -> None:
        self.horizon = int(horizon)
        self.dt = float(dt)

    def predict(self, histories: AgentHistories) -> PredictedTrajectories:
        return PredictedTrajectories.empty(self.horizon, self.dt)


def predictor_for(prediction: str) -> Any:
    """The ``predictor=`` argument of make_observation_builder for a prediction mode."""
    if prediction not in PREDICTION_MODES:
        raise InputError(f"prediction = {prediction!r} is not known (known: "
                         f"{', '.join(PREDICTION_MODES)})")
    if prediction == "graph":
        return "graph"
    if prediction == "cv":
        return None
    return NoPrediction()


def make_policy_builder(town: Any, prediction: str, observation_config: Any = None):
    """An ObservationBuilder for ``town`` (name, Town or .net.xml) with the O_f of ``prediction``."""
    from gp3_ros.observation.builder import make_observation_builder

    return make_observation_builder(town, observation_config, predictor=predictor_for(prediction))

