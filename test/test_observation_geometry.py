"""BEV geometry: where things land in the crop, rotation invariance, lights, the static map."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.core.config import from_dict
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import (LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW, AgentArray, EgoState,
                                StopLines, WorldState)
from gp3_ros.observation.bev import BevConfig, BevGeometry
from gp3_ros.observation.builder import ObservationBuilder, ObservationConfig
from gp3_ros.observation.static_map import (StaticMap, StaticMapConfig, _Geometry, _lane_polygon,
                                            split_polyline)


def _rot(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def straight_road_geometry(theta: float = 0.0, length: float = 200.0) -> _Geometry:
    """Two 3.2 m lanes along +x (rotated by theta about the origin), markings included."""
    r = _rot(theta)
    centre = np.array([[0.0, -1.6], [length, -1.6]])
    left = np.array([[0.0, 1.6], [length, 1.6]])
    lanes = [_lane_polygon(p, 3.2) @ r.T for c in (centre, left) for p in split_polyline(c)]
    solid = [p @ r.T for y in (-3.2, 3.2)
             for p in split_polyline(np.array([[0.0, y], [length, y]]))]
    broken = [np.array([[x, 0.0], [x + 3.0, 0.0]]) @ r.T for x in np.arange(0, length, 6.0)]
    pts = np.concatenate(lanes)
    bbox = (pts[:, 0].min(), pts[:, 1].min(), pts[:, 0].max(), pts[:, 1].max())
    return _Geometry([], [], lanes, [], [], solid, broken, bbox)


def synthetic_map(theta: float = 0.0) -> StaticMap:
    return StaticMap.rasterise(straight_road_geometry(theta), StaticMapConfig(), 5.0)


def agents(xy, yaw, length=4.5, width=1.9, start_id=0) -> AgentArray:
    xy = np.asarray(xy, float).reshape(-1, 2)
    n = xy.shape[0]
    return AgentArray(np.arange(start_id, start_id + n, dtype=np.int64), xy,
                      np.broadcast_to(np.asarray(yaw, float), (n,)).copy(), np.zeros(n),
                      np.full(n, float(length)), np.full(n, float(width)))


def state(ego_xy=(50.0, -1.6), ego_yaw=0.0, vehicles=None, pedestrians=None, lights=None,
          stop_signs=None, route=None) -> WorldState:
    ego = EgoState(x=float(ego_xy[0]), y=float(ego_xy[1]), yaw=float(ego_yaw), speed=0.0, vx=0.0,
                   vy=0.0, steer=0.0, throttle=0.0, brake=0.0)
    return WorldState(0.0, "synthetic", ego, vehicles or AgentArray.empty(),
                      pedestrians or AgentArray.empty(), lights or StopLines.empty(),
                      stop_signs or StopLines.empty(),
                      np.zeros((0, 2)) if route is None else np.asarray(route, float))


def centroid(mask: np.ndarray) -> tuple[float, float]:
    rows, cols = np.nonzero(mask)
    assert rows.size, "empty mask"
    return float(cols.mean()), float(rows.mean())


@pytest.fixture(scope="module")
def smap() -> StaticMap:
    return synthetic_map()


def builder(smap, **overrides) -> ObservationBuilder:
    return ObservationBuilder(from_dict(ObservationConfig, overrides), smap)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.3])
def test_vehicle_ten_metres_ahead_is_fifty_pixels_up(smap, yaw):
    b = builder(smap)
    ego = np.array([60.0, -1.6])
    fwd = np.array([np.cos(yaw), np.sin(yaw)])
    obs = b.build_from_state(state(ego, yaw, vehicles=agents(ego + 10 * fwd, yaw)))
    col, row = centroid(obs.bev[obs.channels.index("vehicles_t0")])
    ego_col, ego_row = b.geom.ego_pixel
    assert (ego_col, ego_row) == (96.0, 152.0)
    assert col == pytest.approx(ego_col, abs=0.6)
    assert row == pytest.approx(ego_row - 50, abs=0.6)


def test_vehicle_to_the_left_appears_left_and_behind_appears_below(smap):
    yaw = 0.4
    b = builder(smap)
    ego = np.array([60.0, -1.6])
    left = np.array([-np.sin(yaw), np.cos(yaw)])
    fwd = np.array([np.cos(yaw), np.sin(yaw)])
    obs = b.build_from_state(state(ego, yaw, vehicles=agents([ego + 5 * left, ego - 4 * fwd], yaw)))
    mask = obs.bev[obs.channels.index("vehicles_t0")]
    ego_col, ego_row = b.geom.ego_pixel
    lab = mask.copy()
    left_half = lab[:, : int(ego_col) - 12]
    col, row = centroid(left_half)
    assert col == pytest.approx(ego_col - 25, abs=0.6) and row == pytest.approx(ego_row, abs=0.6)
    below = lab[int(ego_row) + 5:, int(ego_col) - 6:int(ego_col) + 7]
    assert below.any()  # the one behind is below the ego pixel


def test_box_size_and_orientation(smap):
    b = builder(smap)
    obs = b.build_from_state(state((60, -1.6), 0.0, vehicles=agents([[70, -1.6]], 0.0, 4.0, 2.0)))
    rows, cols = np.nonzero(obs.bev[obs.channels.index("vehicles_t0")])
    # heading up: the 4 m length spans rows (20 px), the 2 m width spans columns (10 px)
    assert rows.max() - rows.min() + 1 == pytest.approx(20, abs=1)
    assert cols.max() - cols.min() + 1 == pytest.approx(10, abs=1)


def test_pedestrians_have_a_minimum_visible_size(smap):
    b = builder(smap)
    obs = b.build_from_state(state(pedestrians=agents([[55, -6.0]], 0.0, 0.3, 0.3)))
    mask = obs.bev[obs.channels.index("pedestrians_t0")]
    assert 16 <= np.count_nonzero(mask) <= 49  # >= 1 m x 1 m at 5 px/m, not a single pixel
    assert not obs.bev[obs.channels.index("vehicles_t0")].any()


def _scene(theta: float):
    r = _rot(theta)
    ego = r @ np.array([60.0, -1.6])
    veh = agents(np.array([[70.0, -1.6], [52.0, 1.6], [64.0, -1.0]]) @ r.T, theta + np.array(
        [0.0, np.pi, 0.2]))
    ped = agents(np.array([[58.0, -5.0]]) @ r.T, theta + 0.5, 0.5, 0.5, start_id=10)
    lights = StopLines(np.array([[[75.0, -3.2], [75.0, 0.0]], [[45.0, 0.0], [45.0, 3.2]]]) @ r.T,
                       np.array([LIGHT_RED, LIGHT_GREEN], np.int8))
    route = np.array([[0.0, -1.6], [200.0, -1.6]]) @ r.T
    return state(ego, theta, veh, ped, lights, route=route)


def _near_match(a: np.ndarray, b: np.ndarray) -> float:
    """Share of a's pixels with a pixel of b within 1 px (3x3), the worse of both directions."""
    import cv2

    a, b = (a > 0).astype(np.uint8), (b > 0).astype(np.uint8)
    k = np.ones((3, 3), np.uint8)
    ab = np.count_nonzero(a & cv2.dilate(b, k)) / max(1, np.count_nonzero(a))
    ba = np.count_nonzero(b & cv2.dilate(a, k)) / max(1, np.count_nonzero(b))
    return min(ab, ba)


@pytest.mark.parametrize("theta", [np.pi / 2, 0.6, -2.0])
def test_rotating_scene_and_ego_gives_the_same_crop(smap, theta):
    """Heading up: rotating the whole world (map included) and the ego changes nothing."""
    ref = builder(smap).build_from_state(_scene(0.0))
    rot = builder(synthetic_map(theta)).build_from_state(_scene(theta))
    for i, name in enumerate(ref.channels):
        a, b = ref.bev[i], rot.bev[i]
        if not a.any() and not b.any():
            continue
        # Same content up to nearest-neighbour rasterisation at another angle (<= 1 px).
        assert _near_match(a, b) > 0.97, name
        assert abs(np.count_nonzero(a) - np.count_nonzero(b)) <= 0.2 * np.count_nonzero(a), name
        assert centroid(a) == pytest.approx(centroid(b), abs=1.0), name
    assert ref.bev[0].any() and ref.bev[1].any() and ref.bev[2].any()


@pytest.mark.parametrize("colour,value", [(LIGHT_RED, 255), (LIGHT_YELLOW, 170),
                                          (LIGHT_GREEN, 80)])
def test_light_colour_shows_in_the_lights_channel_with_its_intensity(smap, colour, value):
    b = builder(smap)
    lights = StopLines(np.array([[[65.0, -3.2], [65.0, 0.0]]]), np.array([colour], np.int8))
    obs = b.build_from_state(state(lights=lights))
    ch = obs.channels.index("lights_t0")
    vals = np.unique(obs.bev[ch])
    assert vals.tolist() == [0, value]
    col, row = centroid(obs.bev[ch])
    assert row == pytest.approx(152 - 15 * 5, abs=1.0)  # 15 m ahead of the ego
    others = [i for i, n in enumerate(obs.channels) if i != ch and n.startswith(("vehicles",
                                                                                  "pedestrians"))]
    assert not obs.bev[others].any()


def test_stop_sign_has_its_own_intensity_or_channel(smap):
    stop = StopLines(np.array([[[65.0, -3.2], [65.0, 0.0]]]), np.array([LIGHT_RED], np.int8))
    obs = builder(smap).build_from_state(state(stop_signs=stop))
    assert np.unique(obs.bev[obs.channels.index("lights_t0")]).tolist() == [0, 210]
    b2 = builder(smap, past={"stop_signs_channel": True})
    obs2 = b2.build_from_state(state(stop_signs=stop))
    assert "stop_signs_t0" in obs2.channels and len(obs2.channels) == 25
    assert np.unique(obs2.bev[obs2.channels.index("stop_signs_t0")]).tolist() == [0, 210]
    assert not obs2.bev[obs2.channels.index("lights_t0")].any()


def test_an_obeyed_stop_sign_is_not_drawn_from_that_frame_on(smap):
    """A stop sign the ego obeyed comes as LIGHT_GREEN: gone from the frame where it changed,
    still drawn in the earlier frames (same segments, new state: not the cached red set)."""
    seg = np.array([[[65.0, -3.2], [65.0, 0.0]]])
    b = builder(smap)
    b.reset()
    for k in range(4):
        st = np.array([LIGHT_GREEN if k == 3 else LIGHT_RED], np.int8)
        b.update(state(stop_signs=StopLines(seg, st)))
    obs = b.build()
    assert not obs.bev[obs.channels.index("lights_t0")].any()
    assert np.unique(obs.bev[obs.channels.index("lights_t-0.4s")]).tolist() == [0, 210]


def test_route_and_static_layers(smap):
    obs = builder(smap).build_from_state(state(route=[[0.0, -1.6], [200.0, -1.6]]))
    road, route, lane = (obs.bev[obs.channels.index(n)] for n in ("road", "route",
                                                                   "lane_boundaries"))
    # ego on its lane: road under the ego pixel, route through it, 15 px (3 m) wide
    assert road[152, 96] == 255 and route[152, 96] == 255
    assert np.count_nonzero(route[100]) == pytest.approx(15, abs=1)
    # road 6.4 m = 32 px wide; solid edges (255) and the dashed centre line (127)
    assert np.count_nonzero(road[100]) == pytest.approx(32, abs=2)
    assert set(np.unique(lane).tolist()) == {0, 127, 255}
    dashed_col = int(round(96 - 1.6 * 5))  # y = 0 is 1.6 m left of the ego
    column = lane[:, dashed_col - 1:dashed_col + 2].max(axis=1)
    assert 0.3 < np.count_nonzero(column == 127) / column.size < 0.7  # 3 m on, 3 m off


def test_outside_the_map_is_empty_not_an_error(smap):
    obs = builder(smap).build_from_state(state((5000.0, 5000.0), 1.0))
    assert not obs.bev.any()


@pytest.mark.slow
def test_large_map_keeps_only_non_empty_tiles():
    """A 6 km straight road: memory ~ the road's tiles, not the bounding box."""
    geom = straight_road_geometry(np.pi / 5, length=6000.0)
    smap = StaticMap.rasterise(geom, StaticMapConfig(tile_px=256, max_decoded_mb=1.0), 5.0)
    rows, cols = smap.shape
    grid_tiles = -(-rows // 256) * -(-cols // 256)
    assert smap.dense() is None  # too big for the budget: tiled path
    assert smap.n_tiles < 0.1 * grid_tiles
    assert smap.compressed_bytes < 2 * 2 ** 20
    b = ObservationBuilder(ObservationConfig(), smap)
    r = _rot(np.pi / 5)
    for s in (100.0, 3000.0, 5900.0):
        ego = r @ np.array([s, -1.6])
        obs = b.build_from_state(state(ego, np.pi / 5))
        assert obs.bev[0][152, 96] == 255
        assert np.count_nonzero(obs.bev[0][100]) == pytest.approx(32, abs=2)
    assert len(smap._lru) <= smap._lru_cap


def _netgenerate(out: Path) -> Path:
    import sumo

    exe = Path(sumo.SUMO_HOME) / "bin" / "netgenerate"
    net = out / "grid.net.xml"
    subprocess.run([str(exe), "--grid", "--grid.number", "3", "--grid.length", "100",
                    "--default.lanenumber", "2", "--tls.guess", "true", "--sidewalks.guess",
                    "--crossings.guess", "--walkingareas", "-o", str(net)], check=True,
                   capture_output=True, timeout=60)
    return net


@pytest.fixture(scope="module")
def grid_net(tmp_path_factory) -> Path:
    return _netgenerate(tmp_path_factory.mktemp("net"))


@pytest.mark.slow
def test_static_map_from_net_layers(grid_net, tmp_path, monkeypatch):
    import sumolib

    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    smap = StaticMap.from_net(grid_net, StaticMapConfig(), 5.0)
    net = sumolib.net.readNet(str(grid_net))
    m = smap.world_to_raster()
    layers = {k: smap.layer(k) for k in ("road", "sidewalk", "lane_solid", "lane_broken")}

    def at(xy):
        c, r = np.rint(m[:, :2] @ np.asarray(xy) + m[:, 2]).astype(int)
        return {k: int(v[r, c]) for k, v in layers.items()}

    edge = net.getEdge("A0B0")
    lanes = edge.getLanes()
    side, veh = lanes[0], lanes[1:]
    mid = lambda lane: np.mean(np.asarray(lane.getShape()), axis=0)  # noqa: E731
    assert not lanes[0].allows("passenger") and veh[0].allows("passenger")
    assert at(mid(side))["road"] == 0 and at(mid(side))["sidewalk"] == 1
    for lane in veh:
        assert at(mid(lane))["road"] == 1 and at(mid(lane))["sidewalk"] == 0
    # the boundary between the two same-direction lanes is broken, the outer edge solid
    assert layers["lane_broken"].any() and layers["lane_solid"].any()
    # cached on disk (atomic, under cache_dir) and memoised
    files = list((tmp_path / "cache" / "bev_maps").glob("*.npz"))
    assert len(files) == 1 and not list((tmp_path / "cache" / "bev_maps").glob("*.tmp*"))
    assert StaticMap.from_net(grid_net, StaticMapConfig(), 5.0) is smap
    StaticMap._memo.clear()
    again = StaticMap.from_net(grid_net, StaticMapConfig(), 5.0)  # from the disk cache
    assert again is not smap and np.array_equal(again.layer("road"), layers["road"])
    files[0].write_bytes(b"corrupt")
    StaticMap._memo.clear()
    rebuilt = StaticMap.from_net(grid_net, StaticMapConfig(), 5.0)
    assert np.array_equal(rebuilt.layer("road"), layers["road"])


def test_static_map_bad_input(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        StaticMap.from_net(tmp_path / "missing.net.xml")
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge id='x'")
    with pytest.raises(InputError, match="bad.net.xml"):
        StaticMap.from_net(bad, use_cache=False)
    with pytest.raises(ConfigError, match="px_per_m"):
        StaticMap.from_net(bad, px_per_m=0.0)


@pytest.mark.parametrize("data,match", [
    ({"bev": {"px_per_m": 0.0}}, "bev.px_per_m"),
    ({"bev": {"px_per_m": -5.0}}, "bev.px_per_m"),
    ({"bev": {"ego_from_bottom_m": 40.0}}, "ego_from_bottom_m"),
    ({"bev": {"width_px": 0}}, "bev.width_px"),
    ({"bev": {"colour": 1}}, "bev.colour is not a known parameter"),
    ({"past": {"green_value": 255}}, "distinct"),
    ({"future": {"steps": 8}}, "future.steps"),
    ({"future": {"classes": ["bicycle"]}}, "future.classes"),
    ({"future": {"modes": "all"}}, "future.modes"),
])
def test_config_validation_errors(data, match):
    with pytest.raises(ConfigError, match=match):
        from_dict(ObservationConfig, data)


def test_geometry_configurable():
    g = BevGeometry(BevConfig(width_px=100, height_px=60, px_per_m=2.0, ego_from_bottom_m=5.0))
    assert g.ego_pixel == (50.0, 50.0)
    m = g.world_to_crop(10.0, 20.0, np.pi / 2)  # heading north
    np.testing.assert_allclose(g.apply(m, np.array([10.0, 30.0])), [50.0, 30.0])  # 10 m ahead
    np.testing.assert_allclose(g.apply(m, np.array([7.0, 20.0])), [44.0, 50.0])  # 3 m left
    inv = g.crop_to_world(10.0, 20.0, np.pi / 2)
    np.testing.assert_allclose(g.apply(inv, np.array([44.0, 50.0])), [7.0, 20.0], atol=1e-12)


def test_overlapping_boxes_leave_no_holes(smap):
    """A group of pedestrians / a queue of cars: the union is filled (no even-odd holes)."""
    peds = agents([[55.0, -6.0], [55.3, -6.2], [55.1, -5.7]], [0.0, 0.7, 1.9], 1.0, 1.0)
    cars = agents([[66.0, -1.6], [68.0, -1.6]], [0.0, 0.3])
    obs = builder(smap).build_from_state(state(vehicles=cars, pedestrians=peds))
    import cv2

    for name in ("pedestrians_t0", "vehicles_t0"):
        mask = (obs.bev[obs.channels.index(name)] > 0).astype(np.uint8)
        contours, hierarchy = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
        assert len(contours) == 1, name  # one blob
        assert hierarchy is None or not (hierarchy[0][:, 3] >= 0).any(), name  # no holes
