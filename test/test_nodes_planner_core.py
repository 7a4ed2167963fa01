"""The planner's logic without DDS: the step table, the fallback and its recovery, the safe stop,
each transition one status at once, a fake clock (PlannerCore, FallbackFuture)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from gp3_ros.core.state import EgoState
from gp3_ros.nodes.planner_core import FALLBACK_MESSAGE, STOP_ACTION, FallbackFuture, PlannerCore
from gp3_ros.nodes.status import StatusReporter
from gp3_ros.nodes.sync import StepInputs
from gp3_ros.nodes.tracks import ProcessTracks

STEP = 100_000_000
H = W = 8


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class FakeFallback:
    def __init__(self):
        self.last_ns = -1

    def on_step(self, s):
        self.last_ns = s.ns

    def render(self, ns, ego, step):
        return np.full((2, H, W), 7, np.uint8) if self.last_ns >= ns else None


def ego():
    return EgoState(0.0, 0.0, 0.0, 4.6, 2.0, 0.0, 0.0, 0.0, 0.0)


def make(prediction_fallback=True):
    clock = Clock()
    commands, statuses, seen = [], [], []
    status = StatusReporter(lambda *a: statuses.append(a), 1.0)
    params = SimpleNamespace(prediction_wait_s=0.3, input_timeout_s=1.0,
                             prediction_fallback=prediction_fallback)

    def act(e, bev):
        seen.append(bev.copy())
        return np.array([0.5, float(bev[-1, 0, 0])])

    fb = FakeFallback()
    core = PlannerCore(params, act, 2, True, fb, status,
                       lambda ns, a: commands.append((ns, tuple(a))), clock=clock,
                       zeros_shape=(H, W))
    return core, clock, commands, statuses, seen


def step(core, i, future=True, objects=True):
    ns = (i + 1) * STEP
    if objects:
        core.on_step(StepInputs(ns, ego(), i, 0, None, None, i == 0))
    core.on_ego(ns, ego(), i, 0)
    core.on_layers(ns, np.zeros((3, H, W), np.uint8))
    if future:
        core.on_future(ns, np.full((2, H, W), 1, np.uint8))
    return ns


def test_a_step_is_commanded_when_its_inputs_are_there_in_channel_order():
    core, clock, commands, statuses, seen = make()
    ns = step(core, 0)
    assert commands == [(ns, (0.5, 1.0))] and seen[0].shape == (5, H, W)
    assert [s[1] for s in statuses] == ["driving"]
    ns2 = step(core, 1, future=False)
    assert len(commands) == 1  # waits for O_f
    core.on_future(ns2, np.full((2, H, W), 1, np.uint8))
    assert commands[-1][0] == ns2 and not core.pending


def test_missing_predictions_mean_one_fallback_status_counted_steps_and_a_recovery():
    core, clock, commands, statuses, _ = make()
    step(core, 0)
    for i in range(1, 21):  # 20 steps without O_f
        ns = step(core, i, future=False)
        core.watchdog()
        assert commands[-1][0] != ns  # not before prediction_wait_s (0.3 s) on the first
        clock.t += 0.35 if i == 1 else 0.03
        core.watchdog()
        assert commands[-1] == (ns, (0.5, 7.0)), i  # the fallback's O_f
    assert core.fallback_steps == 20 and core.fallbacks == 1
    warn = [s for s in statuses if s[0] == "warn"]
    assert len(warn) == 1 and warn[0][1] == FALLBACK_MESSAGE and warn[0][2] == 2 * STEP
    ns = step(core, 21)  # predictions are back
    assert commands[-1] == (ns, (0.5, 1.0)) and not core.on_fallback
    assert statuses[-1][:2] == ("ok", "predictions are back: driving")
    assert core.recoveries == 1 and statuses[-1][3] == {} and len(statuses) == 3


def test_stale_inputs_mean_a_safe_stop_said_once_and_inputs_back_a_recovery():
    core, clock, commands, statuses, _ = make()
    step(core, 0)
    for _ in range(40):  # 4 s without any input
        clock.t += 0.1
        core.watchdog()
    stops = [c for c in commands if c[1] == tuple(STOP_ACTION)]
    assert 3 <= len(stops) <= 4  # repeated once per input_timeout_s
    errors = [s for s in statuses if s[0] == "error"]
    assert len(errors) == 1 and errors[0][1] == "safe stop: no ego state / layers"
    step(core, 1)
    assert statuses[-1][:2] == ("ok", "inputs are back: driving") and core.stops == len(stops)


def test_without_the_fallback_a_step_missing_o_f_runs_into_the_safe_stop():
    core, clock, commands, statuses, _ = make(prediction_fallback=False)
    step(core, 0)
    ns = step(core, 1, future=False)
    for _ in range(12):
        clock.t += 0.1
        core.watchdog()
    assert commands[-1] == (ns, tuple(STOP_ACTION)) and core.fallback_steps == 0
    assert statuses[-1][0] == "error" and statuses[-1][1].startswith("safe stop: ")


def test_fallback_future_draws_the_cadence_prediction_advanced_like_the_builder():
    """FallbackFuture = the builder's own cadence with constant velocity, bit for bit."""
    from gp3_ros.observation.future_masks import FutureMaskGenerator
    from test_observation_builder import scene_states
    from test_prediction_cadence import builder, smap  # noqa: F401

    from gp3_ros.observation.static_map import StaticMap, StaticMapConfig
    from test_observation_geometry import straight_road_geometry

    sm = StaticMap.rasterise(straight_road_geometry(), StaticMapConfig(), 5.0)
    b = builder(sm)
    c = b.config
    tracks = ProcessTracks(c.prediction, c.future)
    fb = FallbackFuture(tracks, FutureMaskGenerator(c.future, c.bev, 0.4),
                        c.prediction.every_steps)
    tracks.listen(fb.on_step)
    b.reset()
    for i, s in enumerate(scene_states(14, seed=4)):
        b.update(s)
        ns = int(round(s.time * 1e9))
        assert fb.render(ns, s.ego, i) is None  # not fed yet
        tracks.step(StepInputs(ns, s.ego, i, 0, s.vehicles, s.pedestrians, i == 0))
        assert fb.render(ns, s.ego, i).tobytes() == b.build().bev[-6:].tobytes(), i


def test_fallback_future_with_a_lag_draws_the_previous_prediction_on_a_cadence_step():
    """lag_steps = 1: step 4 draws step 0's prediction advanced 0.4 s (made while step 0 was
    planned); step 5 draws step 4's advanced 0.1 s."""
    from gp3_ros.observation.builder import ObservationConfig
    from gp3_ros.observation.future_masks import FutureMaskGenerator
    from gp3_ros.prediction.cadence import advance_predictions
    from gp3_ros.prediction.routing import PredictionRouter
    from test_observation_builder import scene_states

    c = ObservationConfig()
    gen = FutureMaskGenerator(c.future, c.bev, 0.4)
    tracks = ProcessTracks(c.prediction, c.future)
    fb = FallbackFuture(tracks, gen, 4, 1)
    tracks.listen(fb.on_step)
    ref = PredictionRouter.from_config(c.prediction, c.future, None)
    made = {}
    for i, s in enumerate(scene_states(7, seed=5)):
        ns = int(round(s.time * 1e9))
        tracks.step(StepInputs(ns, s.ego, i, 0, s.vehicles, s.pedestrians, i == 0))
        ref.push(s.vehicles, s.pedestrians)
        if i % 4 == 0:
            made[i] = (ns, ref.predict((s.ego.x, s.ego.y)))
        use = {0: 0, 1: 0, 2: 0, 3: 0, 4: 0, 5: 4, 6: 4}[i]
        want = gen.render(advance_predictions(made[use][1], (ns - made[use][0]) / 1e9, 6), s.ego)
        assert fb.render(ns, s.ego, i).tobytes() == want.tobytes(), i
