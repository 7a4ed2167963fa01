"""Track history sampling and the constant-velocity / constant-acceleration baselines."""

import numpy as np
import pytest

from gp3_ros.core.state import AgentArray, PEDESTRIAN, VEHICLE
from gp3_ros.prediction.baselines import (ConstantAccelerationPredictor, ConstantVelocityPredictor,
                                          KinematicBaselineConfig)
from gp3_ros.prediction.history import TrackHistory
from gp3_ros.prediction.interface import AgentHistories, PredictedTrajectories
from gp3_ros.core.errors import InputError


def agents(ids, xy):
    n = len(ids)
    return AgentArray(np.asarray(ids, np.int64), np.asarray(xy, float).reshape(n, 2), np.zeros(n),
                      np.zeros(n), np.full(n, 4.0), np.full(n, 2.0))


def test_history_samples_every_stride_steps_ending_now():
    h = TrackHistory(length=3, stride=4)
    for step in range(12):
        # agent 1 moves 1 m per step along x; agent 2 appears at step 7
        ids = [1] + ([2] if step >= 7 else [])
        xy = [[step, 0.0]] + ([[0.0, step]] if step >= 7 else [])
        h.push(agents(ids, xy), VEHICLE)
    hist = h.histories()
    assert list(hist.ids) == [1, 2]
    np.testing.assert_allclose(hist.xy[0, :, 0], [3, 7, 11])
    assert hist.valid[0].all()
    assert list(hist.valid[1]) == [False, True, True]  # sampled at steps 3, 7, 11; present from 7
    np.testing.assert_allclose(hist.xy[1, 1:, 1], [7, 11])
    assert hist.dt == pytest.approx(0.4)


def test_history_drops_gapped_past_and_handles_empty():
    h = TrackHistory(length=3, stride=1)
    assert len(h.histories()) == 0
    h.push(agents([5], [[0, 0]]), PEDESTRIAN)
    h.push(agents([], []), PEDESTRIAN)
    h.push(agents([5], [[2, 0]]), PEDESTRIAN)
    hist = h.histories()
    assert list(hist.valid[0]) == [False, False, True]
    assert hist.agent_class[0] == PEDESTRIAN


def _straight(n_steps=8, v=(2.0, 1.0), a=(0.0, 0.0), dt=0.4):
    t = np.arange(n_steps) * dt
    xy = np.stack([v[0] * t + 0.5 * a[0] * t ** 2, v[1] * t + 0.5 * a[1] * t ** 2], axis=1)
    return AgentHistories(np.array([7]), np.array([VEHICLE], np.uint8), xy[None], np.ones((1, n_steps), bool), dt)


def test_constant_velocity_extrapolates_and_sigma_grows():
    h = _straight()
    pred = ConstantVelocityPredictor(KinematicBaselineConfig(horizon=7, sigma0=0.1, sigma_growth=1.0)).predict(h)
    pred.check()
    last = h.xy[0, -1]
    expected = last + np.array([2.0, 1.0]) * (np.arange(1, 8)[:, None] * 0.4)
    np.testing.assert_allclose(pred.xy[0], expected, atol=1e-9)
    assert np.all(np.diff(pred.sigma[0]) > 0)
    np.testing.assert_allclose(pred.sigma[0, 0], 0.1 + 0.4)


def test_constant_acceleration_recovers_parabola_better_than_cv():
    h = _straight(v=(1.0, 0.0), a=(2.0, 0.0))
    t_future = (8 + np.arange(7)) * 0.4
    truth = np.stack([t_future + t_future ** 2, np.zeros(7)], axis=1)
    ca = ConstantAccelerationPredictor().predict(h).xy[0]
    cv = ConstantVelocityPredictor().predict(h).xy[0]
    assert np.abs(ca - truth).max() < np.abs(cv - truth).max()


def test_single_observation_stands_still_and_empty_input():
    h = AgentHistories(np.array([1]), np.array([0], np.uint8), np.array([[[0, 0], [5, 5]]], float),
                       np.array([[False, True]]), 0.4)
    pred = ConstantVelocityPredictor().predict(h)
    np.testing.assert_allclose(pred.xy[0], 5.0)
    empty = ConstantVelocityPredictor().predict(AgentHistories(
        np.zeros(0, np.int64), np.zeros(0, np.uint8), np.zeros((0, 8, 2)), np.zeros((0, 8), bool)))
    assert empty.xy.shape == (0, 7, 2)


def test_prediction_check_rejects_bad_shapes():
    bad = PredictedTrajectories(np.array([1]), np.array([0], np.uint8), np.zeros((1, 7, 2)), np.zeros((1, 6)))
    with pytest.raises(InputError, match="sigma has shape"):
        bad.check()


def _naive_histories(frames, length, stride):
    """Reference: look every agent of the newest frame up in the sampled past frames by id."""
    ids_now, xy_now = frames[-1]
    out = np.zeros((len(ids_now), length, 2))
    valid = np.zeros((len(ids_now), length), bool)
    for i, agent in enumerate(ids_now):
        for k in range(length):
            idx = len(frames) - 1 - k * stride
            if idx < 0:
                break
            f_ids, f_xy = frames[idx]
            where = np.flatnonzero(f_ids == agent)
            if len(where) == 0:
                break  # only the contiguous recent part counts
            out[i, length - 1 - k] = f_xy[where[0]]
            valid[i, length - 1 - k] = True
    return ids_now, out, valid


def test_history_matches_naive_reference_under_churn_and_slot_reuse():
    rng = np.random.default_rng(3)
    h = TrackHistory(length=4, stride=3, capacity=4)  # tiny capacity: forces growth and recycling
    frames = []
    for step in range(400):
        present = np.flatnonzero(rng.random(40) < 0.3) + 100 * (step // 150)  # ids churn every 150 steps
        xy = rng.normal(size=(len(present), 2))
        perm = rng.permutation(len(present))  # unsorted input order must not matter
        h.push(agents(present[perm], xy[perm]), VEHICLE)
        frames.append((present, xy))
        got = h.histories()
        ids, ref_xy, ref_valid = _naive_histories(frames, 4, 3)
        np.testing.assert_array_equal(got.ids, ids)
        np.testing.assert_array_equal(got.valid, ref_valid)
        np.testing.assert_allclose(np.where(got.valid[..., None], got.xy, 0), ref_xy)


def test_history_rejects_duplicate_ids():
    with pytest.raises(ValueError, match="duplicate"):
        TrackHistory().push(agents([1, 1], [[0, 0], [1, 1]]), VEHICLE)
