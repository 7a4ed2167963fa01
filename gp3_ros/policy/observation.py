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
from gp3_ros.prediction.routing import PREDICTION_MODES


def make_policy_builder(town: Any, prediction: str, observation_config: Any = None):
    """An ObservationBuilder for ``town`` (name, Town or .net.xml) with the O_f of ``prediction``
    (a mode of the one predictor vocabulary, :data:`gp3_ros.prediction.routing.PREDICTION_MODES`:
    the builder resolves it)."""
    from gp3_ros.observation.builder import make_observation_builder  # deferred: policy imports

    if prediction not in PREDICTION_MODES:
        raise InputError(f"prediction = {prediction!r} is not known (known: "
                         f"{', '.join(PREDICTION_MODES)})")
    return make_observation_builder(town, observation_config, predictor=prediction)
