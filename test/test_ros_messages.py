"""Message <-> core conversions without a ROS graph: exact round trips and one-line rejections."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from gp3_ros.core.config import flatten
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, AgentArray, EgoState, StopLines
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.settings import NodesConfig, load_nodes_config
from gp3_ros.nodes.sync import StampSync
from gp3_ros.prediction.interface import PredictedTrajectories

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(7)


def wire(msg):
    """Through the CDR bytes, as a subscriber in another process gets it."""
    return deserialize_message(serialize_message(msg), type(msg))


def agents(n: int, first_id: int = 0) -> AgentArray:
    return AgentArray(np.arange(first_id, first_id + n, dtype=np.int64),
                      RNG.normal(size=(n, 2)) * 300, RNG.normal(size=n), RNG.normal(size=n) * 9,
                      RNG.uniform(0.3, 12, n), RNG.uniform(0.3, 3, n))


def test_objects_and_ego_cross_bit_for_bit():
    v, p = agents(5), agents(3, 1000)
    v2, p2, ns = M.objects_from_msg(wire(M.objects_to_msg(v, p, 12_300_000_000)))
    assert ns == 12_300_000_000
    for a, b in ((v, v2), (p, p2)):
        for k in ("ids", "xy", "yaw", "speed", "length", "width"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
    ego = EgoState(*RNG.normal(size=9).tolist(), length=4.4, width=1.8)
    got, step, episode, ns = M.ego_from_msg(wire(M.ego_to_msg(ego, 17, 3, 5)))
    assert (got, step, episode, ns) == (ego, 17, 3, 5)
    # O_m as the env trained on it: controls clipped to their ranges, velocities to +-100 m/s
    assert M.measurements(got).tobytes() == np.clip(np.array(
        [ego.throttle, ego.brake, ego.steer, ego.vx, ego.vy], np.float32),
        [0, 0, -1, -100, -100], [1, 1, 1, 100, 100]).astype(np.float32).tobytes()


def test_predictions_cross_with_modes_and_origin():
    n, t, m = 4, 7, 3
    pred = PredictedTrajectories(np.array([5, 9, 2, 40]), np.array([0, 1, 0, 1], np.uint8),
                                 RNG.normal(size=(n, t, 2)), RNG.uniform(0, 2, (n, t)), 0.4,
                                 RNG.normal(size=(n, m, t, 2)), RNG.uniform(0, 2, (n, m, t)),
                                 RNG.dirichlet(np.ones(m), n), RNG.normal(size=(n, 2)))
    got, ns = M.predictions_from_msg(wire(M.predictions_to_msg(pred, 77)))
    assert ns == 77
    for k in ("ids", "agent_class", "xy", "sigma", "mode_xy", "mode_sigma", "mode_prob",
              "origin_xy"):
        assert np.array_equal(getattr(got, k), getattr(pred, k)), k
    plain = PredictedTrajectories(pred.ids, pred.agent_class, pred.xy, pred.sigma, 0.4,
                                  origin_xy=pred.origin_xy)
    got, _ = M.predictions_from_msg(wire(M.predictions_to_msg(plain, 1)))
    assert got.mode_xy is None and np.array_equal(got.xy, plain.xy)
    empty, _ = M.predictions_from_msg(wire(M.predictions_to_msg(
        PredictedTrajectories.empty(), 1)))
    assert len(empty) == 0 and empty.origin_xy.shape == (0, 2)


def test_layers_route_lines_and_command_cross():
    bev = RNG.integers(0, 256, (15, 192, 192), dtype=np.uint8)
    got, ns = M.layers_from_image(wire(M.layers_to_image(bev, 3)), 15, 192, 192, "layers")
    assert ns == 3 and np.array_equal(got, bev)
    route = RNG.normal(size=(30, 2)) * 100
    assert np.array_equal(M.route_from_msg(wire(M.route_msg(route, 1))), route)
    lights = StopLines(RNG.normal(size=(4, 2, 2)), np.array([0, 1, 2, 0], np.int8))
    stops = StopLines(RNG.normal(size=(2, 2, 2)), np.full(2, LIGHT_RED, np.int8))
    li, st, _ = M.stop_lines_from_msg(wire(M.stop_lines_to_msg(lights, stops, 1)))
    assert np.array_equal(li.segments, lights.segments) and np.array_equal(li.state, lights.state)
    assert np.array_equal(st.segments, stops.segments) and len(st) == 2
    action = np.array([0.123456789012345, -0.987654321])
    a, ns = M.command_from_msg(wire(M.command_to_msg(action, 9)))
    assert a.tobytes() == action.tobytes() and ns == 9


def test_malformed_messages_are_rejected_with_a_reason():
    v = agents(2)
    msg = M.objects_to_msg(v, AgentArray.empty(), 1)
    bad = wire(msg)
    bad.header.frame_id = "odom"
    with pytest.raises(InputError, match="frame_id 'odom'"):
        M.objects_from_msg(bad)
    bad = wire(msg)
    bad.data = bad.data[:-3]
    with pytest.raises(InputError, match="data bytes"):
        M.objects_from_msg(bad)
    rows = np.frombuffer(bytes(msg.data), M.OBJECT_DTYPE).copy()
    rows["class"][1] = 7
    with pytest.raises(InputError, match="unknown object class 7"):
        M.objects_from_msg(M.table_to_cloud(rows, 1))
    rows["class"][1] = 0
    rows["x"][0] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        M.objects_from_msg(M.table_to_cloud(rows, 1))
    with pytest.raises(InputError, match="fields"):
        M.ego_from_msg(msg)  # an objects table where the ego state belongs
    img = M.layers_to_image(np.zeros((15, 192, 192), np.uint8), 1)
    with pytest.raises(InputError, match="expected 8UC6"):
        M.layers_from_image(img, 6, 192, 192, "future layers")
    img.data = img.data[:100]
    with pytest.raises(InputError, match="bytes"):
        M.layers_from_image(img, 15, 192, 192, "layers")
    cmd = M.command_to_msg(np.array([np.nan, 0.0]), 1)
    with pytest.raises(InputError, match="finite"):
        M.command_from_msg(cmd)
    cmd = M.command_to_msg(np.array([0.5, 1.5]), 1)
    with pytest.raises(InputError, match=r"in \[-1, 1\]"):
        M.command_from_msg(cmd)


def test_stamp_sync_completes_steps_in_order():
    s = StampSync(["ego", "objects"])
    assert s.put("ego", 100, "e1") is None
    assert s.put("objects", 200, "o2") is None
    assert s.put("objects", 100, "o1") == {"ego": "e1", "objects": "o1"}
    assert s.put("ego", 300, "e3") is None
    assert s.put("objects", 300, "o3") == {"ego": "e3", "objects": "o3"}
    assert s.dropped == 1 and not s.pending()  # step 200 never completed
    assert s.put("ego", 200, "late") is None  # older than what was handled


def test_nodes_yaml_is_the_documented_defaults_and_a_ros_params_file():
    assert load_nodes_config() == NodesConfig()
    text = (ROOT / "config" / "nodes.yaml").read_text()
    for name in C.NODE_EXECUTABLES:
        assert re.search(rf"^{name}:\n  ros__parameters:\n", text, re.M), name
    for key, (_, doc) in flatten(NodesConfig()).items():
        assert doc, key
    with pytest.raises(ConfigError, match="prediction_wait_s"):
        from gp3_ros.core.config import from_dict

        from_dict(NodesConfig, {"planner_node": {"ros__parameters": {"prediction_wait_s": 2.0}}})


def test_msg_docs_cover_every_topic_and_field():
    text = (ROOT / "msg_docs" / "topics.md").read_text()
    for t in C.TOPICS:
        row = next((line for line in text.splitlines() if line.startswith(f"| `{t.name}` |")),
                   None)
        assert row is not None, t.name
        assert t.type_name.replace("/msg/", "/") in row, t.name
    for dtype in (M.EGO_DTYPE, M.OBJECT_DTYPE, M.PREDICTION_DTYPE, M.STOP_LINE_DTYPE):
        for name in dtype.names:
            assert f"| `{name}` |" in text, name
    channels = (ROOT / "msg_docs" / "observation_channels.md").read_text()
    assert "future_t+2.4s" in channels and "vehicles_t0" in channels


def test_rgb_and_occupancy_views():
    from gp3_ros.observation.bev import BevConfig, BevGeometry

    geom = BevGeometry(BevConfig())
    layers = np.zeros((6, 192, 192), np.uint8)
    layers[2, 40, 96] = 255
    grid = M.occupancy_msg(layers, geom.crop_to_world(10.0, 5.0, 0.3), geom.ppm, 4)
    data = np.frombuffer(bytes(grid.data), np.int8).reshape(192, 192)
    assert data.max() == 100 and data[191 - 40, 96] == 100 and grid.info.resolution == 0.2
    img = M.rgb_image(np.ones((4, 5, 3)) * 0.5, 1)
    assert img.encoding == "rgb8" and len(img.data) == 60
    assert LIGHT_GREEN == 0  # the stop-line table's state values are the core's
