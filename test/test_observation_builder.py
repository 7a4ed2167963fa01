"""ObservationBuilder: channel layout, past frames, predictions, determinism, the env hook."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from gp3_ros.core.config import from_dict, load_config
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, AgentArray, EgoState, StopLines, WorldState
from gp3_ros.observation.builder import (Observation, ObservationBuilder, ObservationConfig,
                                         load_observation_config, make_observation_builder)
from gp3_ros.observation.static_map import StaticMap, StaticMapConfig
from gp3_ros.prediction.interface import PredictedTrajectories
from test_observation_geometry import straight_road_geometry


@pytest.fixture(scope="module")
def smap() -> StaticMap:
    return StaticMap.rasterise(straight_road_geometry(), StaticMapConfig(), 5.0)


def make(smap, predictor=None, **overrides) -> ObservationBuilder:
    return ObservationBuilder(from_dict(ObservationConfig, overrides), smap, predictor)


def scene_states(n=30, seed=0) -> list[WorldState]:
    """A driving scene: the ego and traffic moving east, pedestrians, a light turning red."""
    rng = np.random.default_rng(seed)
    vxy = np.c_[rng.uniform(40, 110, 6), rng.choice([-1.6, 1.6], 6)]
    vyaw = np.where(vxy[:, 1] < 0, 0.0, np.pi)
    pxy = np.array([[60.0, -4.0], [70.0, 4.0], [75.0, -4.0], [85.0, 4.0]])
    out = []
    for t in range(n):
        ego = EgoState(x=50.0 + 0.8 * t, y=-1.6, yaw=0.01 * t, speed=8.0, vx=8.0, vy=0.1,
                       steer=-0.05, throttle=0.4, brake=0.0)
        v = AgentArray(np.arange(6, dtype=np.int64) + 1,
                       vxy + 0.7 * t * np.c_[np.cos(vyaw), np.sin(vyaw)], vyaw.copy(),
                       np.full(6, 7.0), np.full(6, 4.5), np.full(6, 1.9))
        keep = np.arange(6) != (t % 7)  # an agent flickers out now and then
        p = AgentArray(np.arange(4, dtype=np.int64) + 100, pxy + [0.15 * t, 0.0], np.zeros(4),
                       np.full(4, 1.2), np.full(4, 0.5), np.full(4, 0.5))
        lights = StopLines(np.array([[[80.0, -3.2], [80.0, 0.0]]]),
                           np.array([LIGHT_GREEN if t < 15 else LIGHT_RED], np.int8))
        stops = StopLines(np.array([[[70.0, 0.0], [70.0, 3.2]]]), np.array([LIGHT_RED], np.int8))
        out.append(WorldState(0.1 * t, "synthetic", ego, v.select(keep), p, lights, stops,
                              np.array([[0.0, -1.6], [200.0, -1.6]])))
    return out


def run(builder, states) -> list[Observation]:
    builder.reset()
    obs = []
    for s in states:
        builder.update(s)
        obs.append(builder.build())
    return obs


def test_default_layout_is_21_channels(smap):
    b = make(smap)
    table = b.channel_table()
    assert b.n_channels == 21 and len(table) == 21
    groups = [row[1] for row in table]
    assert groups.count("O_c") == 3 and groups.count("O_p") == 12 and groups.count("O_f") == 6
    assert [r[0] for r in table[:3]] == ["road", "route", "lane_boundaries"]
    assert b.channels[3:7] == ["vehicles_t-1.2s", "vehicles_t-0.8s", "vehicles_t-0.4s",
                               "vehicles_t0"]
    assert b.channels[-1] == "future_t+2.4s"
    assert all(len(r) == 4 and all(isinstance(x, str) and x for x in r) for r in table)
    obs = b.build_from_state(scene_states(1)[0])
    assert obs.bev.shape == (21, 192, 192) and obs.bev.dtype == np.uint8
    assert obs.channels == b.channels


@pytest.mark.parametrize("overrides,expected", [
    ({"past": {"frames": 2}}, 3 + 2 * 3 + 6),
    ({"past": {"frames": 6}}, 3 + 6 * 3 + 6),
    ({"future": {"steps": 7}, "prediction": {"every_steps": 1}}, 3 + 12 + 7),
    ({"future": {"steps": 0}}, 15),
    ({"future": {"steps": 3, "separate_classes": True}}, 3 + 12 + 6),
    ({"past": {"stop_signs_channel": True}}, 21 + 4),
    ({"context": {"sidewalks": True}}, 22),
    ({"bev": {"width_px": 128, "height_px": 96, "ego_from_bottom_m": 4.0}}, 21),
])
def test_config_changes_the_layout_consistently(smap, overrides, expected):
    b = make(smap, **overrides)
    assert b.n_channels == expected == len(b.channels) == len(set(b.channels))
    obs = run(b, scene_states(14))[-1]
    h, w = b.geom.height, b.geom.width
    assert obs.bev.shape == (expected, h, w)
    space = b.observation_space()
    assert space["bev"].shape == (expected, h, w)
    assert space.contains(obs.as_dict())


def test_shipped_yaml_equals_the_documented_defaults():
    assert load_observation_config() == ObservationConfig()
    assert load_config(ObservationConfig, None, "observation.yaml").future.steps == 6


def test_measurements(smap):
    s = scene_states(1)[0]
    obs = make(smap).build_from_state(s)
    assert obs.measurements.dtype == np.float32
    np.testing.assert_allclose(obs.measurements, [0.4, 0.0, -0.05, 8.0, 0.1], rtol=1e-6)


def test_past_frames_are_4_steps_apart_in_the_current_ego_frame(smap):
    b = make(smap)
    states = scene_states(20)
    obs = run(b, states)
    # before k frames exist, the oldest is repeated
    first = obs[0]
    idx = [first.channels.index(f"vehicles_{t}") for t in ("t-1.2s", "t-0.8s", "t-0.4s", "t0")]
    assert all(np.array_equal(first.bev[idx[0]], first.bev[i]) for i in idx)
    # later: vehicles_t-0.4s holds the boxes of 4 steps ago, drawn in the current ego frame
    ref = make(smap)
    now = states[19]
    past = copy.deepcopy(states[15])
    past.ego = now.ego  # the past agents seen from today's ego pose
    alone = ref.build_from_state(past)
    np.testing.assert_array_equal(obs[19].bev[idx[2]], alone.bev[alone.channels.index(
        "vehicles_t0")])
    ped = [obs[19].channels.index(f"pedestrians_{t}") for t in ("t-1.2s", "t0")]
    assert obs[19].bev[ped[1]].any()
    assert not np.array_equal(obs[19].bev[ped[0]], obs[19].bev[ped[1]])
    lights = obs[19].bev[obs[19].channels.index("lights_t0")]
    old_lights = obs[19].bev[obs[19].channels.index("lights_t-0.8s")]
    assert 255 in lights and 80 not in lights  # red now (t >= 15)
    assert 80 in old_lights  # green 0.8 s ago
    assert 210 in lights  # the stop sign


def test_future_masks_follow_the_predictor(smap):
    class Fixed:
        """A predictor that puts every agent 10 m ahead of the ego at every step."""

        horizon = 7

        def __init__(self):
            self.calls = 0

        def predict(self, h):
            self.calls += 1
            n = len(h)
            xy = np.broadcast_to(np.array([58.0 + 10.0, -1.6]), (n, 7, 2)).copy()
            return PredictedTrajectories(h.ids, h.agent_class, xy, np.full((n, 7), 0.2), h.dt)

    fixed = Fixed()
    b = make(smap, predictor={"vehicle": fixed, "pedestrian": fixed})
    s = scene_states(1)[0]
    s.ego = dataclasses.replace(s.ego, x=58.0, yaw=0.0)
    obs = b.build_from_state(s)
    f0 = obs.bev[obs.channels.index("future_t+0.4s")]
    r, c = np.unravel_index(np.argmax(f0), f0.shape)
    assert (r, c) == (152 - 50, 96) and f0.max() == 255
    assert fixed.calls == 1  # one predictor for both classes: one batched call
    pv, pp = Fixed(), Fixed()
    two = make(smap, predictor={"vehicle": pv, "pedestrian": pp})
    assert np.array_equal(two.build_from_state(s).bev, obs.bev)
    assert (pv.calls, pp.calls) == (1, 1)  # one call per distinct predictor
    with pytest.raises(ConfigError, match="horizon"):
        short = Fixed()
        short.horizon = 3
        make(smap, predictor=short)


def test_prediction_range_and_cv_default(smap):
    b = make(smap, prediction={"range_m": 5.0})
    obs = run(b, scene_states(10))[-1]
    near = make(smap)
    obs_near = run(near, scene_states(10))[-1]
    fut = [i for i, n in enumerate(obs.channels) if n.startswith("future")]
    assert obs_near.bev[fut].any()  # constant velocity predictions of the traffic
    assert obs.bev[fut].sum() < obs_near.bev[fut].sum()


def test_determinism_bit_for_bit(smap):
    states = scene_states(25)
    a = run(make(smap), states)
    b_builder = make(smap)
    b = run(b_builder, copy.deepcopy(states))
    c = run(b_builder, states)  # replay on the same builder after reset
    for x, y, z in zip(a, b, c):
        assert x.bev.tobytes() == y.bev.tobytes() == z.bev.tobytes()
        assert x.measurements.tobytes() == y.measurements.tobytes()
    single = make(smap)
    assert (single.build_from_state(states[7]).bev.tobytes()
            == single.build_from_state(states[7]).bev.tobytes())


def test_update_copies_what_it_keeps(smap):
    b = make(smap)
    s = scene_states(1)[0]
    b.reset()
    b.update(s)
    before = b.build().bev.copy()
    s.vehicles.xy[:] += 30.0  # the caller reuses its buffers
    s.lights.state[:] = LIGHT_RED
    after = b.build().bev
    np.testing.assert_array_equal(before[3:15], after[3:15])


def test_errors(smap):
    b = make(smap)
    with pytest.raises(InputError, match="before update"):
        b.build()
    with pytest.raises(InputError, match="StaticMap"):
        ObservationBuilder(ObservationConfig(), None)
    other = StaticMap.rasterise(straight_road_geometry(), StaticMapConfig(), 4.0)
    with pytest.raises(ConfigError, match="px_per_m"):
        ObservationBuilder(ObservationConfig(), other)


@pytest.mark.slow
def test_env_call_pattern_with_a_net(tmp_path, monkeypatch):
    """make_observation_builder on a .net.xml, then reset / update / build as DrivingEnv does."""
    from test_observation_geometry import _netgenerate

    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    net = _netgenerate(tmp_path)
    b = make_observation_builder(net)
    space = b.observation_space()
    b.reset()
    for s in scene_states(8):
        b.update(s)
        sample = b.build().as_dict()
        assert space.contains(sample)
    assert set(sample) == {"bev", "measurements"}
    with pytest.raises(InputError):
        make_observation_builder(tmp_path / "nope.net.xml")


def test_channel_doc_lists_the_default_table(smap):
    """msg_docs/observation_channels.md shows exactly the default channel_table()."""
    from gp3_ros.core.paths import share_dir

    text = (share_dir() / "msg_docs" / "observation_channels.md").read_text()
    for i, (name, group, source, values) in enumerate(make(smap).channel_table()):
        assert f"| {i} | `{name}` | {group} | {source} | {values} |" in text, name


@pytest.mark.slow
def test_driving_env_hook_end_to_end_is_deterministic(tmp_path, monkeypatch):
    """DrivingEnv(observation_builder=...) on a small user net: valid samples, and the same seed
    gives the same observations bit for bit (world + builder)."""
    from test_observation_geometry import _netgenerate

    from gp3_ros.env.driving_env import DrivingEnv
    from gp3_ros.world.towns import town_from_net

    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    town = town_from_net(_netgenerate(tmp_path))
    builder = make_observation_builder(town.net_path)
    env = DrivingEnv(town, "regular", seed=5, ego_driver="sumo", observation_builder=builder)
    try:
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=5)
            seq = [obs["bev"].tobytes() + obs["measurements"].tobytes()]
            for _ in range(25):
                obs, _, term, trunc, _ = env.step(np.zeros(2))
                assert env.observation_space.contains(obs)
                seq.append(obs["bev"].tobytes() + obs["measurements"].tobytes())
                if term or trunc:
                    break
            runs.append(seq)
        assert runs[0] == runs[1]
        assert obs["bev"][0].any()  # the road under and around the ego
    finally:
        env.close()


def test_predictions_of_two_predictors_keep_their_modes():
    from gp3_ros.observation.builder import _concat_predictions

    def part(n, m, t, cls):
        return PredictedTrajectories(np.arange(n), np.full(n, cls, np.uint8), np.zeros((n, t, 2)),
                                     np.ones((n, t)), 0.4, np.zeros((n, m, t, 2)),
                                     np.ones((n, m, t)), np.full((n, m), 1.0 / m))

    both = _concat_predictions([part(2, 3, 7, 0), part(1, 3, 6, 1)])
    assert both.xy.shape == (3, 6, 2) and both.mode_xy.shape == (3, 3, 6, 2)
    assert both.mode_prob.shape == (3, 3) and both.check() is both
    mixed = _concat_predictions([part(2, 3, 7, 0), part(1, 2, 7, 1)])
    assert mixed.mode_xy is None and mixed.xy.shape == (3, 7, 2)  # unequal mode counts: dropped


def test_route_changes_are_noticed_even_in_place(smap):
    b = make(smap)
    s = scene_states(1)[0]
    s.route_xy = np.array([[0.0, -1.6], [200.0, -1.6]])
    first = b.build_from_state(s).bev[1].copy()
    s.route_xy[:, 1] = 1.6  # same array object, edited in place: the left lane now
    second = b.build_from_state(s).bev[1]
    assert first.any() and second.any() and not np.array_equal(first, second)


def test_predictor_names():
    from gp3_ros.observation.builder import resolve_predictor

    assert resolve_predictor("constant_velocity") is None
    obj = object()
    assert resolve_predictor(obj) is obj
    with pytest.raises(InputError, match="not known"):
        resolve_predictor("oracle")


def test_a_builder_without_track_histories_renders_the_same_layers(smap):
    """The ROS bridge's builder (track_history=False) keeps no histories: its O_c + O_p and its
    O_f from predictions passed in are the full builder's, bit for bit; it cannot predict."""
    full, bare = make(smap), ObservationBuilder(ObservationConfig(), smap, track_history=False)
    assert bare.router is None
    for b in (full, bare):
        b.reset()
    for i, s in enumerate(scene_states(12, seed=6)):
        full.update(s)
        bare.update(s)
        assert bare.step == full.step == i
        pred = full.cadenced_prediction()
        assert bare.context_past_layers().tobytes() == full.context_past_layers().tobytes()
        assert bare.build(pred).bev.tobytes() == full.build(pred).bev.tobytes()
    with pytest.raises(InputError, match="no track histories"):
        bare.build()
