"""Prediction cadence and routing: predictions passed in, interpolation between predictions."""

from __future__ import annotations

import numpy as np
import pytest

from gp3_ros.core.config import from_dict
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import VEHICLE, AgentArray
from gp3_ros.observation.builder import ObservationBuilder, ObservationConfig
from gp3_ros.observation.future_masks import FutureMaskGenerator
from gp3_ros.observation.static_map import StaticMap, StaticMapConfig
from gp3_ros.prediction.cadence import advance_predictions
from gp3_ros.prediction.interface import PredictedTrajectories
from gp3_ros.prediction.routing import PredictionRouter
from test_observation_builder import scene_states
from test_observation_geometry import straight_road_geometry


@pytest.fixture(scope="module")
def smap() -> StaticMap:
    return StaticMap.rasterise(straight_road_geometry(), StaticMapConfig(), 5.0)


def builder(smap, **overrides) -> ObservationBuilder:
    return ObservationBuilder(from_dict(ObservationConfig, overrides), smap, None)


def test_every_step_reproduces_predicting_every_step(smap):
    """every_steps=1: O_f is the fresh prediction of every step, drawn as given."""
    states = scene_states(30, seed=3)
    b = builder(smap, prediction={"every_steps": 1})
    ref = builder(smap, prediction={"every_steps": 1})
    cfg = b.config
    router = PredictionRouter.from_config(cfg.prediction, cfg.future)
    gen = FutureMaskGenerator(cfg.future, cfg.bev, 0.4)
    b.reset()
    ref.reset()
    for s in states:
        b.update(s)
        ref.update(s)
        router.push(s.vehicles, s.pedestrians)
        obs = b.build()
        pred = router.predict(s.ego.xy)
        passed = ref.build(pred)  # predictions made elsewhere, passed in
        assert obs.bev.tobytes() == passed.bev.tobytes()
        assert obs.bev[-6:].tobytes() == gen.render(pred, s.ego).tobytes()
        assert obs.bev[:15].tobytes() == b.context_past_layers().tobytes()


def test_cadence_equals_the_node_pipeline(smap):
    """every_steps=4: what the future_mask_node computes from 2.5 Hz predictions and 10 Hz ego
    poses (fresh router, elapsed time from the state times) equals the builder's O_f."""
    states = scene_states(30, seed=1)
    b = builder(smap)
    assert b.config.prediction.every_steps == 4
    router = PredictionRouter.from_config(b.config.prediction, b.config.future)
    gen = FutureMaskGenerator(b.config.future, b.config.bev, 0.4)
    b.reset()
    fresh = builder(smap, prediction={"every_steps": 1})
    fresh.reset()
    last = None
    differs = 0
    for step, s in enumerate(states):
        b.update(s)
        fresh.update(s)
        router.push(s.vehicles, s.pedestrians)
        if step % 4 == 0:
            last = (s.time, router.predict(s.ego.xy))
        obs = b.build()
        node = gen.render(advance_predictions(last[1], s.time - last[0], 6), s.ego)
        assert obs.bev[-6:].tobytes() == node.tobytes(), step
        other = fresh.build()
        assert obs.bev[:15].tobytes() == other.bev[:15].tobytes()
        if step % 4 == 0:
            assert obs.bev.tobytes() == other.bev.tobytes()  # a prediction step: as fresh
        else:
            differs += obs.bev[-6:].tobytes() != other.bev[-6:].tobytes()
    assert differs > 10  # in between, the interpolated prediction is drawn (not a fresh one)


def test_interpolation_of_a_straight_line_is_the_line():
    n, t = 3, 7
    origin = np.array([[0.0, 0.0], [10.0, 5.0], [-3.0, 2.0]])
    vel = np.array([[5.0, 0.0], [0.0, -2.0], [1.0, 1.0]])
    k = np.arange(1, t + 1) * 0.4
    xy = origin[:, None] + vel[:, None] * k[None, :, None]
    sigma = np.broadcast_to(0.3 + 0.6 * k, (n, t)).copy()
    modes = np.stack([xy, xy + 1.0], axis=1)
    pred = PredictedTrajectories(np.arange(n), np.zeros(n, np.uint8), xy, sigma, 0.4, modes,
                                 np.stack([sigma, sigma], 1), np.full((n, 2), 0.5), origin)
    assert advance_predictions(pred, 0.0, 6) is pred
    for j in (1, 2, 3):
        adv = advance_predictions(pred, j * 0.1 + 1e-7, 6)
        tau = j * 0.1 + np.arange(1, 7) * 0.4
        np.testing.assert_allclose(adv.xy, origin[:, None] + vel[:, None] * tau[None, :, None],
                                   atol=1e-12)
        np.testing.assert_allclose(adv.sigma[0], 0.3 + 0.6 * tau, atol=1e-12)
        np.testing.assert_allclose(adv.mode_xy[:, 0], adv.xy, atol=1e-12)
        assert adv.xy.shape == (n, 6, 2) and adv.check() is adv
    with pytest.raises(InputError, match="horizon"):
        advance_predictions(pred, 0.5, 6)
    with pytest.raises(InputError, match="future"):
        advance_predictions(pred, -0.1, 6)
    pred.origin_xy = None
    with pytest.raises(InputError, match="origin_xy"):
        advance_predictions(pred, 0.1, 6)


def test_agents_seen_after_the_prediction_wait_for_the_next_one(smap):
    states = scene_states(9, seed=0)
    for s in states:  # the 6 vehicles are there from the start, vehicle 50 from step 1 on
        s.vehicles = AgentArray(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0),
                                np.zeros(0), np.zeros(0), np.zeros(0))
        s.pedestrians = AgentArray.empty()
    for s in states[1:]:
        s.vehicles = AgentArray(np.array([50]), np.array([[s.ego.x + 12.0, s.ego.y]]),
                                np.zeros(1), np.full(1, 5.0), np.full(1, 4.5), np.full(1, 1.9))
    b = builder(smap)
    b.reset()
    drawn = []
    for s in states:
        b.update(s)
        drawn.append(bool(b.build().bev[-6:].any()))
    assert drawn == [False, False, False, False, True, True, True, True, True]
    step, pred = b.last_prediction
    assert step == 8 and pred.ids.tolist() == [50] and pred.agent_class.tolist() == [VEHICLE]


def test_a_cadence_past_the_horizon_is_refused(smap):
    with pytest.raises(ConfigError, match="every_steps = 6"):
        builder(smap, prediction={"every_steps": 6})
    assert builder(smap, prediction={"every_steps": 8}, future={"steps": 5}).n_channels == 20


def test_the_scheduler_predicts_on_the_cadence_and_advances_in_between():
    """Fresh predictions at steps 0, 4, 8 (and at the first step asked after a reset, whatever
    it is); in between, the last one advanced by the elapsed steps; a reset forgets it."""
    from gp3_ros.prediction.cadence import PredictionScheduler

    made = []
    xy = np.cumsum(np.full((1, 7, 2), 0.4), axis=1)  # 1 m/s along x and y

    def predict():
        made.append(step)
        return PredictedTrajectories(np.array([1]), np.array([VEHICLE], np.uint8), xy + step,
                                     np.full((1, 7), 0.5), 0.4, origin_xy=np.full((1, 2),
                                                                                  float(step)))

    sched = PredictionScheduler(every_steps=4, steps_rendered=6)
    for step in range(10):
        out = sched.prediction_for(step, predict)
        base = 4 * (step // 4)
        np.testing.assert_allclose(out.xy[0, 0], base + 0.4 + (step - base) * 0.1)
        assert sched.last[0] == base
    assert made == [0, 4, 8]
    sched.reset()
    for step in (3, 4, 5):
        sched.prediction_for(step, predict)
    assert made == [0, 4, 8, 3, 4] and sched.last[0] == 4


def test_lag_1_in_the_builder_equals_the_future_mask_node_with_lag_1(smap):
    """prediction.lag_steps = 1: the builder's O_f of every step equals the future-mask node's
    (FutureMaskCore, lag 1, fed the 2.5 Hz predictions stamped in ns); it differs from lag 0 on
    the prediction steps only (there the previous prediction advanced 0.4 s is drawn)."""
    from gp3_ros.nodes.future_mask_core import FutureMaskCore

    states = scene_states(30, seed=1)
    lag1, lag0 = builder(smap, prediction={"lag_steps": 1}), builder(smap)
    assert lag0.config.prediction.lag_steps == 0  # the default keeps today's observations
    cfg = lag1.config
    router = PredictionRouter.from_config(cfg.prediction, cfg.future)
    gen = FutureMaskGenerator(cfg.future, cfg.bev, 0.4)
    drawn = {}
    core = FutureMaskCore(gen.render, 4, 6, "exact",
                          lambda ns, layers, ego: drawn.__setitem__(ns, layers), lag_steps=1)
    lag1.reset()
    lag0.reset()
    differs = []
    for step, s in enumerate(states):
        ns = int(round(s.time * 1000)) * 1_000_000
        lag1.update(s)
        lag0.update(s)
        router.push(s.vehicles, s.pedestrians)
        core.on_ego(ns, s.ego, step, 0)
        if step % 4 == 0:
            core.on_prediction(ns, router.predict(s.ego.xy))
        a, b = lag1.build().bev, lag0.build().bev
        assert a[-6:].tobytes() == drawn[ns].tobytes(), step
        assert a[:15].tobytes() == b[:15].tobytes()
        if a.tobytes() != b.tobytes():
            differs.append(step)
    assert differs and set(differs) <= {4, 8, 12, 16, 20, 24, 28}


def test_a_lag_past_the_horizon_is_refused(smap):
    assert builder(smap, prediction={"lag_steps": 1}).config.prediction.lag_steps == 1
    with pytest.raises(ConfigError, match="lag_steps = 2"):
        builder(smap, prediction={"lag_steps": 2})
