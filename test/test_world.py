"""DrivingWorld: determinism, ego placement, traffic reacting to the ego, state contents,
trajectory logging round trip."""

import json
import math

import numpy as np
import pytest

from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED, LIGHT_YELLOW
from gp3_ros.world.sumo_session import EGO_ID, sumo_angle_to_yaw, yaw_to_sumo_angle
from gp3_ros.world.trajectory_log import TrajectoryLog, list_trajectory_logs, load_trajectory_log
from gp3_ros.world.world import DrivingWorld, load_world_config


@pytest.fixture(scope="module")
def world():
    w = DrivingWorld(town="town01", density="regular", seed=0)
    yield w
    w.close()


def drive(world, seed, n, policy):
    state = world.reset(seed=seed)
    xs = [state.ego.xy.copy()]
    others = []
    for k in range(n):
        r = world.step(policy(k))
        xs.append(r.state.ego.xy.copy())
        others.append(r.state.vehicles.xy.copy())
        if r.terminated or r.truncated:
            break
    return np.array(xs), others


def wavy(k):
    return np.array([0.6, 0.3 * math.sin(k / 7.0)])


def test_angle_conversions():
    for yaw in np.linspace(-3.1, 3.1, 13):
        assert float(sumo_angle_to_yaw(yaw_to_sumo_angle(yaw))) == pytest.approx(yaw)
    assert float(sumo_angle_to_yaw(0.0)) == pytest.approx(math.pi / 2)  # north
    assert float(sumo_angle_to_yaw(90.0)) == pytest.approx(0.0)  # east


def test_same_seed_same_trajectory_bit_for_bit(world):
    a, oa = drive(world, 11, 120, wavy)
    b, ob = drive(world, 11, 120, wavy)
    assert a.shape == b.shape
    assert np.array_equal(a, b)
    assert len(oa) == len(ob) and all(np.array_equal(x, y) for x, y in zip(oa, ob))
    c, _ = drive(world, 12, 120, wavy)
    assert c.shape != a.shape or not np.array_equal(a, c)


def test_ego_is_where_the_model_says(world):
    world.reset(seed=3)
    ts = world.session.ts
    for k in range(40):
        r = world.step([0.5, 0.0])
        if r.terminated:
            break
        fx, fy = world.model.front_bumper
        sx, sy = ts.vehicle.getPosition(EGO_ID)
        assert (sx, sy) == pytest.approx((fx, fy), abs=1e-6)
        assert ts.vehicle.getAngle(EGO_ID) == pytest.approx(
            yaw_to_sumo_angle(world.model.yaw), abs=1e-6)
        # The state reports the box centre, half a length behind the bumper.
        e = r.state.ego
        assert math.hypot(fx - e.x, fy - e.y) == pytest.approx(0.5 * e.length)
    assert r.state.ego.speed > 0


def test_state_contents(world):
    state = world.reset(seed=5)
    assert state.town == "town01"
    assert state.route_xy.shape[1] == 2 and len(state.route_xy) > 10
    idx = world.index
    assert state.lights.segments.shape == idx.light_lines.shape
    assert set(np.unique(state.lights.state)) <= {LIGHT_GREEN, LIGHT_YELLOW, LIGHT_RED}
    assert np.all(state.stop_signs.state == LIGHT_RED)
    # Colours agree with SUMO's signal strings.
    ts = world.session.ts
    for i in range(min(10, len(idx.light_lines))):
        ch = ts.trafficlight.getRedYellowGreenState(idx.light_tls[i])[idx.light_link[i]]
        want = LIGHT_RED if ch in "rRu" else LIGHT_YELLOW if ch in "yY" else LIGHT_GREEN
        assert state.lights.state[i] == want
    for _ in range(30):
        state = world.step([0.3, 0.0]).state
    n = len(state.vehicles)
    if n:
        assert state.vehicles.ids.dtype == np.int64 and np.all(state.vehicles.ids >= 0)
        d = np.hypot(*(state.vehicles.xy - state.ego.xy).T)
        assert np.all(d <= world.cfg.read_radius_m + 10.0)
        assert np.all(state.vehicles.length > 0)
    assert world.ego_id not in set(state.vehicles.ids.tolist())


def _long_first_lane_seed(world, min_len):
    for seed in range(100):
        world.reset(seed=seed)
        li = world.index.lanes[str(world.route.lane_ids[0])]
        if li.length - world.cfg.spawn_offset_m > min_len:
            return seed
    pytest.fail("no route with a long first lane among 100 seeds")


def test_follower_brakes_behind_a_stopped_ego():
    w = DrivingWorld(town="town01", density="empty", seed=0)
    try:
        seed = _long_first_lane_seed(w, 70.0)
        w.reset(seed=seed)
        ts = w.session.ts
        lane = str(w.route.lane_ids[0])
        # Drive ~40 m, then stop on the lane.
        for _ in range(45):
            w.step([0.6, 0.0])
        while w.state.ego.speed > 0:
            w.step([-1.0, 0.0])
        ego_pos = ts.vehicle.getLanePosition(EGO_ID)
        assert ts.vehicle.getLaneID(EGO_ID) == lane and ego_pos > 30.0
        ts.route.add("follower_route", w.route.edges)
        ts.vehicle.add("follower", "follower_route", departLane=str(w.index.lanes[lane].index),
                       departPos="0", departSpeed="10")
        min_gap = math.inf
        infractions = []
        for _ in range(150):
            r = w.step([-1.0, 0.0])
            infractions += r.infractions
            if "follower" in ts.vehicle.getIDList():
                gap = ego_pos - w.cfg.ego.length - ts.vehicle.getLanePosition("follower")
                min_gap = min(min_gap, gap)
        assert "follower" in ts.vehicle.getIDList()
        assert ts.vehicle.getSpeed("follower") < 0.1  # it stopped behind the ego
        assert 0.0 < min_gap < 10.0  # close behind, never into it
        assert not [i for i in infractions if i.kind == "collision_vehicle"]
    finally:
        w.close()


def test_only_the_last_reset_world_may_step(world):
    other = DrivingWorld(town="town01", density="empty", seed=0)
    other.reset(seed=1)
    with pytest.raises(RuntimeError, match="another DrivingWorld"):
        world.step([0.0, 0.0])
    other.step([0.0, 0.0])
    world.reset(seed=1)  # takes the simulation back


def test_trajectory_log_round_trip(world, tmp_path):
    cfg = world.cfg
    log = TrajectoryLog(tmp_path, "town01", "regular", sensor_range=cfg.sensor_range_m,
                        stride=4, max_frames=30)
    from gp3_ros.agents.autopilot import RouteFollowerAgent

    states = []
    for ep in range(2):
        state = world.reset(seed=20 + ep)
        agent, info = RouteFollowerAgent(world), {}
        log.begin_episode(20 + ep)
        log.record(state, world.ego_id)
        states.append(state)
        for k in range(150):
            r = world.step(agent.act(state, info))
            state, info = r.state, r.info
            log.record(r.state, world.ego_id)
            states.append(r.state)
            if r.terminated or r.truncated:
                break
        log.end_episode()
    log.close()
    dirs = list_trajectory_logs(tmp_path)
    assert [d.name for d in dirs] == ["ep000000_part000", "ep000000_part001",
                                      "ep000001_part000", "ep000001_part001"]
    assert dirs and all(not d.name.startswith(".") for d in dirs)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp dirs left
    d0 = load_trajectory_log(dirs[0])
    meta = d0["meta"]
    assert meta["format_version"] == 1 and meta["dt"] == pytest.approx(0.4)
    assert meta["town"] == "town01" and meta["density"] == "regular" and meta["frames"] == 30
    for key in ("vehicles", "pedestrians", "ego"):
        cols = d0[key]
        assert set(cols) == {"frame", "agent_id", "x", "y", "yaw", "speed", "length", "width"}
        assert cols["frame"].dtype == np.int64 and cols["agent_id"].dtype == np.int64
        assert cols["x"].dtype == np.float64
        assert len({len(v) for v in cols.values()}) == 1
    ego = d0["ego"]
    assert np.array_equal(ego["frame"], np.arange(30))
    assert np.all(ego["agent_id"] == world.ego_id)
    # Frame k of the first directory = the state of step 4k of episode 0.
    for k in (0, 7, 29):
        s = states[4 * k]
        assert ego["x"][k] == s.ego.x and ego["y"][k] == s.ego.y
        sel = d0["vehicles"]["frame"] == k
        d = np.hypot(*(s.vehicles.xy - s.ego.xy).T)
        want = np.sort(s.vehicles.ids[d <= cfg.sensor_range_m])
        assert np.array_equal(np.sort(d0["vehicles"]["agent_id"][sel]), want)
    v = d0["vehicles"]
    if len(v["x"]):
        d = np.hypot(v["x"] - ego["x"][v["frame"]], v["y"] - ego["y"][v["frame"]])
        assert np.all(d <= cfg.sensor_range_m + 1e-9)
    json.loads((dirs[0] / "meta.json").read_text())


def test_config_errors_name_field_and_value(tmp_path):
    from gp3_ros.core.errors import ConfigError

    p = tmp_path / "w.yaml"
    p.write_text("ego:\n  wheelbase: 0.1\n")
    with pytest.raises(ConfigError, match=r"ego.wheelbase = 0.1"):
        load_world_config(p)
    p.write_text("warmup_s: -3\n")
    with pytest.raises(ConfigError, match="warmup_s"):
        load_world_config(p)
