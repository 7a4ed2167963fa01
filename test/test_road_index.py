"""RoadIndex on networks generated here with netgenerate (lights, stop signs, sidewalks)."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW
from gp3_ros.rules.road_index import RoadIndex
from netgen import netgenerate


GRID = ["--grid", "--grid.number", "3", "--grid.length", "100", "--tls.guess", "true",
        "--tls.guess.threshold", "40", "--sidewalks.guess", "--crossings.guess", "--walkingareas"]


@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    d = tmp_path_factory.mktemp("nets")
    return {
        "grid": netgenerate(d / "grid.net.xml", *GRID),
        "allway": netgenerate(d / "allway.net.xml", "--grid", "--grid.number", "3",
                              "--grid.length", "100", "--default-junction-type", "allway_stop",
                              "--sidewalks.guess"),
        "pstop": netgenerate(d / "pstop.net.xml", "--grid", "--grid.number", "3",
                             "--grid.length", "100", "--default-junction-type", "priority_stop"),
    }


def test_signalised_links_and_light_lines(nets):
    idx = RoadIndex.from_net(nets["grid"])
    assert len(idx.tls_ids) > 0
    assert len(idx.light_lines) == len(idx.via_tls) > 0
    for i, via in enumerate(idx.light_via):
        tls, link = idx.via_tls[via]
        assert (idx.light_tls[i], idx.light_link[i]) == (tls, link)
        lane = idx.lanes[idx.light_lane[i]]
        assert lane.vehicle and not lane.internal and idx.lanes[via].internal
        seg = idx.light_lines[i]
        # Centred on the lane end, one lane width long, perpendicular to the last segment.
        np.testing.assert_allclose(seg.mean(axis=0), lane.shape[-1], atol=1e-9)
        assert np.hypot(*(seg[1] - seg[0])) == pytest.approx(lane.width)
        t = lane.shape[-1] - lane.shape[-2]
        assert abs(np.dot(t, seg[1] - seg[0])) < 1e-6
        assert idx.light_line_of_via[via] == i
    # The via-lane starts where the incoming lane ends.
    for via, frm in idx.via_from.items():
        np.testing.assert_allclose(idx.lanes[via].shape[0], idx.lanes[frm].shape[-1], atol=0.5)


def test_light_states_from_state_strings(nets):
    idx = RoadIndex.from_net(nets["grid"])
    tls = idx.tls_ids[0]
    rows = np.flatnonzero(idx.light_tls == tls)
    n = int(idx.light_link[rows].max()) + 1
    state = "".join("rGy"[k % 3] for k in range(n))
    states = {t: "G" * 40 for t in idx.tls_ids}
    states[tls] = state
    for _ in range(2):  # the first call learns the layout, the second uses the fast path
        out = idx.light_states(states)
        for r in rows:
            want = {"r": LIGHT_RED, "G": LIGHT_GREEN, "y": LIGHT_YELLOW}[state[idx.light_link[r]]]
            assert out[r] == want
        others = np.setdiff1d(np.arange(len(out)), rows)
        assert (out[others] == LIGHT_GREEN).all()
    # A missing tls counts as green (unknown is no hazard).
    del states[tls]
    assert (idx.light_states(states)[rows] == LIGHT_GREEN).all()


def test_drivable_area_excludes_sidewalks(nets):
    idx = RoadIndex.from_net(nets["grid"])
    lane = idx.lanes["A0A1_1"]  # vehicle lane next to the sidewalk A0A1_0
    side = idx.lanes["A0A1_0"]
    assert lane.vehicle and not side.vehicle
    mid_lane = lane.shape.mean(axis=0)
    mid_side = side.shape.mean(axis=0)
    junction = np.array(idx.net.getNode("B1").getCoord())
    pts = np.array([mid_lane, mid_side, junction, [1e4, 1e4]])
    assert idx.on_drivable(pts).tolist() == [True, False, True, False]
    assert idx.on_drivable(np.zeros((0, 2))).shape == (0,)


def test_nearest_lane_prefers_heading_and_gives_tangent(nets):
    idx = RoadIndex.from_net(nets["grid"])
    lane = idx.lanes["A0A1_1"]
    p = lane.shape.mean(axis=0)
    t = lane.shape[-1] - lane.shape[0]
    yaw = float(np.arctan2(t[1], t[0]))
    lid, dist, tan = idx.nearest_lane(p, yaw)
    assert lid == "A0A1_1" and dist < 1e-6 and tan == pytest.approx(yaw)
    assert idx.lane_tangent("A0A1_1", p) == pytest.approx(yaw)
    # Driving the wrong way on it still reports that lane, with its own tangent.
    lid, _, tan = idx.nearest_lane(p, yaw + np.pi)
    assert lid == "A0A1_1" and tan == pytest.approx(yaw)
    assert idx.nearest_lane([1e5, 1e5], 0.0)[0] == ""


@pytest.mark.parametrize("name,state", [("allway", "w"), ("pstop", "s")])
def test_stop_controlled_links(nets, name, state):
    idx = RoadIndex.from_net(nets[name])
    assert len(idx.stop_sign_lines) == len(idx.via_stop) > 0
    assert set(idx.via_stop.values()) == {state}
    assert len(idx.light_lines) == 0
    for i, via in enumerate(idx.stop_via):
        lane = idx.lanes[idx.stop_lane[i]]
        np.testing.assert_allclose(idx.stop_sign_lines[i].mean(axis=0), lane.shape[-1])


def test_memoised_and_bad_input(nets, tmp_path):
    assert RoadIndex.from_net(nets["grid"]) is RoadIndex.from_net(str(nets["grid"]))
    with pytest.raises(InputError, match="does not exist"):
        RoadIndex.from_net(tmp_path / "missing.net.xml")
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge id='a'")
    with pytest.raises(InputError, match="not a readable SUMO network"):
        RoadIndex.from_net(bad)


def test_grade_crossing_is_not_a_collision(tmp_path):
    """Two roads crossing without a junction (a bridge in a flat net): crossing traffic there
    is on another level; parallel traffic or traffic away from the bridge still collides."""
    import sumo

    from gp3_ros.core.state import AgentArray, EgoState
    from gp3_ros.rules.config import load_rules_config
    from gp3_ros.rules.infractions import InfractionMonitor, StepInput
    from gp3_ros.rules.route import RouteProjection

    (tmp_path / "n.nod.xml").write_text(
        '<nodes><node id="a" x="0" y="0"/><node id="b" x="200" y="0"/>'
        '<node id="c" x="100" y="-100"/><node id="d" x="100" y="100"/></nodes>')
    (tmp_path / "n.edg.xml").write_text(
        '<edges><edge id="ab" from="a" to="b" numLanes="1" speed="13.9"/>'
        '<edge id="cd" from="c" to="d" numLanes="1" speed="13.9"/></edges>')
    net = tmp_path / "bridge.net.xml"
    exe = Path(sumo.SUMO_HOME) / "bin" / "netconvert"
    subprocess.run([str(exe), "-n", str(tmp_path / "n.nod.xml"), "-e", str(tmp_path / "n.edg.xml"),
                    "-o", str(net)], check=True, capture_output=True)
    idx = RoadIndex.from_net(net)
    ab, cd = idx.lanes["ab_0"].shape, idx.lanes["cd_0"].shape  # netconvert shifts the origin
    x0, y0 = float(cd[0, 0]), float(ab[0, 1])
    assert len(idx.grade_crossings) >= 1
    assert np.hypot(*(idx.grade_crossings - [x0, y0]).T).min() < 1.0
    mon = InfractionMonitor(idx, load_rules_config())
    mon.reset(None)
    proj = RouteProjection(0.0, 0.0, 0.0, 0, 0.0)

    def kinds(t, ego_x, agent_xy, agent_yaw):
        ego = EgoState(ego_x, y0, 0.0, 10.0, 10.0, 0, 0, 0, 0)
        a = AgentArray(np.array([t * 10], np.int64), np.array([agent_xy], float) + [0.0, y0],
                       np.array([agent_yaw]), np.array([10.0]), np.array([4.5]), np.array([1.9]))
        return [i.kind for i in mon.step(StepInput(t, ego, "ab_0", a, AgentArray.empty(), {},
                                                   proj, 10.0))]

    assert kinds(0, x0, [x0 + 0.5, 0.0], np.pi / 2) == []  # on the bridge above / below
    assert kinds(1, x0, [x0 + 2.0, 0.0], 0.0) == ["collision_vehicle"]  # same level
    assert kinds(2, 40.0, [40.0, 0.0], np.pi / 2) == ["collision_vehicle"]  # away from it


def test_the_costly_geometry_is_cached_on_disk_per_network(tmp_path, monkeypatch):
    """A second process (here: the memo cleared) reads the drivable area, the pedestrian-exposed
    area and the grade crossings from the cache instead of building the unions again, and gets
    the same index; an unreadable cache file is rebuilt."""
    import shapely

    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    net = netgenerate(tmp_path / "g.net.xml", "--grid", "--grid.number", "3", "--grid.length",
                      "100", "--sidewalks.guess", "--crossings.guess", "--walkingareas")
    first = RoadIndex.from_net(net)
    files = list((tmp_path / "cache" / "road_index").glob("*.npz"))
    assert len(files) == 1
    built, original = [], RoadIndex._drivable_area
    monkeypatch.setattr(RoadIndex, "_drivable_area",
                        lambda self, n: built.append(1) or original(self, n))
    RoadIndex._cache.clear()
    second = RoadIndex.from_net(net)
    assert second is not first and built == []  # read, not built
    assert shapely.equals_exact(first.drivable, second.drivable, 0.0)
    assert shapely.equals_exact(first.pedestrian_exposed_area, second.pedestrian_exposed_area,
                                0.0)
    assert np.array_equal(first.grade_crossings, second.grade_crossings)
    pts = np.random.default_rng(0).uniform(-20, 320, (500, 2))
    assert np.array_equal(first.on_drivable(pts), second.on_drivable(pts))
    files[0].write_bytes(b"not an npz")
    RoadIndex._cache.clear()
    third = RoadIndex.from_net(net)
    assert built == [1]
    assert np.array_equal(first.on_drivable(pts), third.on_drivable(pts))
    assert np.load(files[0])["drivable"].size > 0  # rewritten
