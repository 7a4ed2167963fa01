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
