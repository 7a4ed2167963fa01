"""The one "which prediction applies now" function (gp3_ros.prediction.cadence.prediction_step_for)
agrees with the offline builder's cadence, and the lag it allows fits the predicted horizon."""

from __future__ import annotations

import pytest

from gp3_ros.core.errors import ConfigError
from gp3_ros.prediction.cadence import check_cadence, prediction_step_for
from test_observation_builder import scene_states
from test_prediction_cadence import builder, smap  # noqa: F401  (fixture)


def test_the_builder_draws_the_prediction_of_the_step_the_function_names(smap):  # noqa: F811
    b = builder(smap)
    every = b.config.prediction.every_steps
    b.reset()
    for step, s in enumerate(scene_states(14, seed=2)):
        b.update(s)
        b.build()
        assert b.last_prediction[0] == prediction_step_for(step, every), step


@pytest.mark.parametrize("every,lag,expected", [
    (4, 0, [0, 0, 0, 0, 4, 4, 4, 4, 8, 8]),
    (4, 1, [0, 0, 0, 0, 0, 4, 4, 4, 4, 8]),
    (1, 0, list(range(10))),
    (1, 1, [0, 0, 1, 2, 3, 4, 5, 6, 7, 8]),
])
def test_prediction_step_for(every, lag, expected):
    assert [prediction_step_for(s, every, lag) for s in range(10)] == expected


def test_a_lag_is_refused_where_the_horizon_does_not_reach():
    check_cadence(4, 6, 7, lag_steps=1)  # 0.4 + 6 x 0.4 = 2.8 s: exactly the horizon
    with pytest.raises(ConfigError, match="lag_steps = 2"):
        check_cadence(4, 6, 7, lag_steps=2)


def test_the_scheduler_with_a_lag_predicts_on_the_cadence_and_draws_the_named_prediction():
    import numpy as np

    from gp3_ros.prediction.cadence import PredictionScheduler, advance_predictions
    from gp3_ros.prediction.interface import PredictedTrajectories

    def pred_made_at(step: int) -> PredictedTrajectories:
        xy = np.stack([np.arange(1, 8) * 0.4 * 5.0 + step, np.zeros(7)], axis=1)[None]
        return PredictedTrajectories(np.array([1]), np.array([0]), xy, np.full((1, 7), 0.5),
                                     0.4, origin_xy=np.array([[float(step), 0.0]]))

    for lag in (0, 1):
        sched = PredictionScheduler(4, 6, lag_steps=lag)
        calls = []
        for step in range(10):
            got = sched.prediction_for(step, lambda s=step: calls.append(s) or pred_made_at(s))
            use = prediction_step_for(step, 4, lag)
            want = advance_predictions(pred_made_at(use), (step - use) * 0.1, 6)
            assert np.array_equal(got.xy, want.xy), (lag, step)
        assert calls == [0, 4, 8]
    sched.reset()
    calls = []
    sched.prediction_for(6, lambda: calls.append(6) or pred_made_at(6))  # first after a reset
    assert calls == [6]
