"""The future-mask node's matching without DDS: exact (lockstep) waits for the prediction the
cadence names, latest (realtime) takes the newest at or before the step; drawing a step drops
the older ones still waiting; a prediction too old is rejected."""

from __future__ import annotations

import numpy as np

from gp3_ros.nodes.future_mask_core import FutureMaskCore
from gp3_ros.prediction.interface import PredictedTrajectories

STEP = 100_000_000


def pred(tag: float) -> PredictedTrajectories:
    xy = np.stack([np.arange(1, 8) * 2.0 + tag, np.zeros(7)], axis=1)[None]
    return PredictedTrajectories(np.array([1]), np.array([0]), xy, np.full((1, 7), 0.5), 0.4,
                                 origin_xy=np.array([[tag, 0.0]]))


def make(match, lag=0):
    out, rejected = [], []
    core = FutureMaskCore(lambda p, ego: p, 4, 6, match,
                          lambda ns, layers, ego: out.append((ns, layers)),
                          lambda what, e, ns: rejected.append((what, ns)), lag)
    return core, out, rejected


def test_exact_waits_for_the_prediction_of_the_named_step_and_advances_it():
    core, out, _ = make("exact")
    for step in range(3):
        core.on_ego(step * STEP, None, step, 0)
    assert out == []  # waiting for step 0's prediction
    core.on_prediction(0, pred(0.0))
    assert [ns for ns, _ in out] == [0, STEP, 2 * STEP]
    assert out[0][1].xy is not None and np.allclose(out[2][1].origin_xy, [[0.0, 0.0]])
    assert np.allclose(out[2][1].xy[0, 0], [2.0 * (0.2 + 0.4) / 0.4, 0.0])  # advanced 0.2 s
    core.on_ego(4 * STEP, None, 4, 0)
    assert len(out) == 3  # step 4 draws its own prediction: not there yet
    core.on_prediction(4 * STEP, pred(10.0))
    assert out[-1][0] == 4 * STEP and out[-1][1].xy[0, 0, 0] == 12.0  # as made (no advance)


def test_exact_with_a_lag_draws_a_prediction_step_from_the_previous_prediction():
    core, out, _ = make("exact", lag=1)
    core.on_prediction(0, pred(0.0))
    for step in range(6):
        core.on_ego(step * STEP, None, step, 0)
    assert [ns for ns, _ in out] == [0, STEP, 2 * STEP, 3 * STEP, 4 * STEP]  # 5 waits for 4's
    core.on_prediction(4 * STEP, pred(10.0))
    assert out[-1][0] == 5 * STEP and np.allclose(out[-1][1].origin_xy, [[10.0, 0.0]])


def test_latest_takes_the_newest_drops_older_waiting_steps_and_rejects_a_stale_one():
    core, out, rejected = make("latest")
    core.on_ego(1 * STEP, None, 1, 0)
    core.on_ego(2 * STEP, None, 2, 0)
    assert out == []
    core.on_prediction(2 * STEP, pred(5.0))  # too new for step 1; step 2 drawn, 1 dropped
    assert [ns for ns, _ in out] == [2 * STEP] and not core.egos
    core.on_prediction(0, pred(0.0))
    core.on_ego(3 * STEP, None, 3, 0)
    assert np.allclose(out[-1][1].origin_xy, [[5.0, 0.0]])  # the newest at or before it
    core.on_ego(30 * STEP, None, 30, 0)  # 2.8 s after the newest: past its horizon
    assert rejected == [("predictions", 30 * STEP)] and len(out) == 2
