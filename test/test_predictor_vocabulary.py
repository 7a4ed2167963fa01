"""One predictor vocabulary: ``graph | cv | none`` (and ``constant_velocity``, the older spelling
of ``cv``) resolved by one core function, the same predictors a policy's prediction mode gives."""

from __future__ import annotations

import numpy as np
import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import PEDESTRIAN, VEHICLE
from gp3_ros.prediction.baselines import ConstantVelocityPredictor, NoPrediction
from gp3_ros.prediction.graph.predictor import GraphPredictor
from gp3_ros.prediction.routing import (PREDICTION_MODES, PREDICTOR_NAMES, per_class_predictors,
                                        resolve_predictor)
from test_observation_builder import make, scene_states, smap  # noqa: F401  (fixture)


def test_every_name_resolves_to_its_predictor():
    cv = ConstantVelocityPredictor()
    assert resolve_predictor("cv", cv) is cv and resolve_predictor("constant_velocity", cv) is cv
    assert resolve_predictor("cv") is None  # the caller's default: constant velocity
    assert isinstance(resolve_predictor("none"), NoPrediction)
    assert isinstance(resolve_predictor("graph"), GraphPredictor)
    obj = object()
    assert resolve_predictor(obj) is obj and resolve_predictor(None) is None
    with pytest.raises(InputError, match="'oracle' is not known"):
        resolve_predictor("oracle")
    assert set(PREDICTION_MODES) <= set(PREDICTOR_NAMES)


def test_cv_and_none_and_the_default_are_one_constant_velocity(smap):  # noqa: F811
    """``None`` and ``"cv"`` draw the same O_f bit for bit (the configured constant velocity);
    ``"none"`` draws none; per class, a name goes through the same function."""
    states = scene_states(12, seed=4)
    bevs = {}
    for name in (None, "cv", "constant_velocity", "none", {"vehicle": "cv", "pedestrian": "none"}):
        b = make(smap, resolve_predictor(name))
        b.reset()
        out = []
        for s in states:
            b.update(s)
            out.append(b.build().bev)
        bevs[str(name)] = np.stack(out)
    nf = 6  # the default future channels
    assert bevs["None"][:, -nf:].any()
    assert bevs["cv"].tobytes() == bevs["None"].tobytes() == bevs["constant_velocity"].tobytes()
    assert not bevs["none"][:, -nf:].any()
    assert bevs["none"][:, :-nf].tobytes() == bevs["None"][:, :-nf].tobytes()
    mixed = bevs[str({"vehicle": "cv", "pedestrian": "none"})]
    assert mixed[:, -nf:].any() and mixed[:, -nf:].sum() < bevs["None"][:, -nf:].sum()
    b = make(smap)
    per = per_class_predictors({"vehicle": "none"}, b.config.prediction.baseline)
    assert isinstance(per[VEHICLE], NoPrediction)
    assert isinstance(per[PEDESTRIAN], ConstantVelocityPredictor)


def test_a_policys_prediction_modes_are_the_vocabulary():
    from gp3_ros.policy import PREDICTION_MODES as POLICY_MODES

    assert tuple(POLICY_MODES) == PREDICTION_MODES
