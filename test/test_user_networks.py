"""Any road network a user brings (issue 11): dead ends, one-way islands, lane gaps, bus lanes,
compressed and broken files, short edges, pedestrians without sidewalks, the commands on --net.

Every network is built here (plain XML + netconvert, or netgenerate), small enough for seconds.
"""

import dataclasses
import gzip
import json
import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gp3_ros.core.errors import InputError
from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import planning_graph, plan_route
from gp3_ros.world import towns as T
from netgen import netgenerate

REPO = Path(__file__).resolve().parents[1]


def _netconvert(d: Path, name: str, nodes: dict, edges: list[str], *opts: str) -> Path:
    (d / f"{name}.nod.xml").write_text(
        "<nodes>" + "".join(f'<node id="{n}" x="{x}" y="{y}"/>' for n, (x, y) in nodes.items())
        + "</nodes>")
    (d / f"{name}.edg.xml").write_text("<edges>" + "".join(edges) + "</edges>")
    out = d / f"{name}.net.xml"
    subprocess.run([str(T.sumo_home() / "bin" / "netconvert"), "-n", str(d / f"{name}.nod.xml"),
                    "-e", str(d / f"{name}.edg.xml"), "-o", str(out), "--no-warnings", *opts],
                   check=True, capture_output=True, env=T._sumo_env())
    return out


def _road(a, b, lanes=1, speed=13.89, both=True, inner=""):
    def one(x, y):
        return (f'<edge id="{x}{y}" from="{x}" to="{y}" numLanes="{lanes}" speed="{speed}">'
                f'{inner}</edge>')
    return one(a, b) + (one(b, a) if both else "")


@pytest.fixture(scope="module")
def nets(tmp_path_factory):
    d = tmp_path_factory.mktemp("user_nets")
    out = {}
    # A loop with a diagonal (the strongly connected part, with a 1.5 m edge S-T), a two-way
    # dead-end spur B-E, a one-way fragment D->F and a disconnected two-way island G-H; no
    # turnarounds anywhere, so nothing returns from a dead end.
    nodes = {"A": (0, 0), "B": (150, 0), "C": (150, 150), "T": (71.5, 150), "S": (70, 150),
             "D": (0, 150), "E": (300, 0), "F": (-150, 150), "G": (400, 400), "H": (550, 400)}
    edges = [_road("A", "B", 2), _road("B", "C"), _road("C", "T"), _road("T", "S"),
             _road("S", "D"), _road("D", "A"), _road("A", "C"), _road("B", "E"),
             _road("D", "F", both=False), _road("G", "H")]
    out["stress"] = _netconvert(d, "stress", nodes, edges, "--no-turnarounds")
    # One junction with four dead-end arms: no edge can be reached twice (a tree).
    nodes = {"J": (0, 0), "N": (0, 200), "S": (0, -200), "E": (200, 0), "W": (-200, 0)}
    out["tree"] = _netconvert(d, "tree", nodes, [_road("J", k) for k in "NSEW"],
                              "--no-turnarounds")
    # Lanes 3.2 m apart but 3.0 m wide (as on real imports), and a bus-only rightmost lane.
    nodes = {"P": (0, 0), "Q": (200, 0)}
    net = _netconvert(d, "gaps", nodes, [
        _road("P", "Q", 3, inner='<lane index="0" allow="bus"/>')])
    text = net.read_text()
    text = re.sub(r'(<lane id="(?:PQ|QP)_\d"[^>]*?) speed=', r'\1 width="3.00" speed=', text)
    net.write_text(text)
    out["gaps"] = net
    # Slow roads get sidewalks, the fast ring road does not (its lanes let people walk on them).
    nodes = {f"n{i}{j}": (150 * i, 150 * j) for i in range(3) for j in range(2)}
    edges = [_road("n00", "n10"), _road("n10", "n20"), _road("n01", "n11"), _road("n11", "n21"),
             _road("n00", "n01", speed=22.0), _road("n10", "n11"), _road("n20", "n21", speed=22.0)]
    out["sidewalks"] = _netconvert(d, "sidewalks", nodes, edges, "--sidewalks.guess",
                                   "--sidewalks.guess.max-speed", "13.9", "--crossings.guess",
                                   "--walkingareas")
    return out


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GP3_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


# ------------------------------------------------------------------ dead ends and islands

def test_routes_stay_on_the_largest_strongly_connected_component(nets):
    index = RoadIndex.from_net(nets["stress"])
    g = planning_graph(index)
    assert g.mode == "scc" and "strongly connected" in g.note
    loop = {"AB", "BA", "BC", "CB", "CT", "TC", "TS", "ST", "SD", "DS", "DA", "AD", "AC", "CA"}
    assert set(g.planning) == loop  # no spur, no one-way fragment, no island
    rng = np.random.default_rng(0)
    for _ in range(25):
        r = plan_route(index, rng, 200.0)
        assert set(r.edges) <= loop and r.length >= 200.0
        # wherever a route ends, the next one can start there without a U-turn
        nxt = plan_route(index, rng, 0.0, start_edge=r.edges[-1])
        assert nxt.edges[0] == r.edges[-1] and set(nxt.edges) <= loop
    # From a dead-end spur nothing goes on: a one-line error, quickly.
    with pytest.raises(InputError, match="nothing reachable from edge 'BE'"):
        plan_route(index, rng, 0.0, start_edge="BE")


def test_a_tree_network_plans_on_everything(nets):
    g = planning_graph(RoadIndex.from_net(nets["tree"]))
    assert g.mode == "open" and len(g.planning) == 8


def _autopilot_routes(world, seed, n_routes, max_steps=6000):
    from gp3_ros.agents.autopilot import AutopilotAgent

    agent = AutopilotAgent(seed)
    state = world.reset(seed=seed)
    agent.reset(state)
    info, starts, steps, r = {}, [], 0, None
    while len(world.route_logs) < n_routes and steps < max_steps:
        r = world.step(agent.act(state, info))
        state, info = r.state, r.info
        steps += 1
        if info.get("new_route"):
            p = world.projection
            starts.append((p.s, p.deviation))
        if r.terminated or r.truncated:
            break
    return r, starts


@pytest.mark.slow
def test_world_chains_routes_on_a_net_with_dead_ends_and_a_short_edge(nets):
    from gp3_ros.world.world import DrivingWorld

    world = DrivingWorld(town=str(nets["stress"]), density="empty", seed=0, ego_driver="sumo")
    try:
        ends = []
        orig = world._start_next_route
        world._start_next_route = lambda ego, lane: (ends.append(world.route.edges[-1]),
                                                     orig(ego, lane))[1]
        r, starts = _autopilot_routes(world, 4, 6)
        assert {"ST", "TS"} & set(ends)  # seed 4 ends routes on the 1.5 m edge
        logs = world.route_logs
        assert len(logs) >= 6 and all(l.ended_by == "arrived" for l in logs), \
            [(l.ended_by, l.infractions) for l in logs]
        # Each next route starts where the ego is (also after a route ending on the 1.5 m
        # edge, whose end lies ahead of the ego at arrival): no jump, no route_deviation.
        assert starts and all(s < 1.0 and dev < 0.5 for s, dev in starts), starts
    finally:
        world.close()


def test_tree_network_ends_the_episode_with_its_route_and_keeps_it(nets):
    from gp3_ros.world.world import DrivingWorld

    world = DrivingWorld(town=str(nets["tree"]), density="empty", seed=0, ego_driver="sumo")
    try:
        r, _ = _autopilot_routes(world, 1, 5)
        assert r.truncated and not r.terminated and "end_of_network" in r.info
        assert [l.ended_by for l in world.route_logs] == ["arrived"]
        with pytest.raises(RuntimeError, match="call reset"):
            world.step([0.0, 0.0])
        world.reset(seed=2)  # and the next episode starts normally
        assert world.step([0.0, 0.0]).state.ego is not None
    finally:
        world.close()


def test_episode_limit_is_its_own_end_reason_and_left_out_of_the_metrics(nets):
    from gp3_ros.metrics.driving import RouteRecord, aggregate
    from gp3_ros.world.world import DrivingWorld, load_world_config

    cfg = dataclasses.replace(load_world_config(), max_episode_steps=40)
    world = DrivingWorld(cfg, str(nets["stress"]), "empty", 0, ego_driver="sumo")
    try:
        r, _ = _autopilot_routes(world, 5, 3)
        assert r.truncated and world.steps == 40
        (log,) = world.route_logs
        assert log.ended_by == "episode_limit" and not log.completed
        rec = log.to_record("stress")
    finally:
        world.close()
    done = RouteRecord(300.0, 300.0, 1.0, completed=True, end_reason="arrived")
    agg = aggregate([done, rec])
    assert agg["n_routes"] == 1 and agg["success_rate"] == 1.0
    assert aggregate([done, dataclasses.replace(rec, end_reason="timeout")])["n_routes"] == 2


@pytest.mark.slow
def test_drive_cli_on_a_tree_network_keeps_every_route(nets, cache):
    env = dict(os.environ, GP3_CACHE=str(cache))
    res = subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "drive", "--agent",
                          "autopilot", "--net", str(nets["tree"]), "--routes", "3",
                          "--density", "empty", "--json"], capture_output=True, text=True,
                         env=env, cwd=REPO, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    assert len(out["routes"]) == 3 and out["aggregate"]["success_rate"] == 1.0
    assert out["town"].startswith("tree-")


# ------------------------------------------------------------------ drivable area

def test_no_sliver_between_lanes_and_bus_lanes_are_road(nets, cache):
    from gp3_ros.observation.static_map import StaticMap, StaticMapConfig

    index = RoadIndex.from_net(nets["gaps"])
    lanes = [index.lanes[f"PQ_{i}"] for i in range(3)]
    assert [li.width for li in lanes] == [3.0, 3.0, 3.0]
    assert not lanes[0].vehicle and lanes[0].road  # bus only: not for routes, but road
    x = 100.0
    ys = [float(np.interp(x, li.shape[:, 0], li.shape[:, 1])) for li in lanes]
    gaps = [(ys[0] + ys[1]) / 2, (ys[1] + ys[2]) / 2]  # 0.2 m strips between the lanes
    for y in gaps:
        assert not any(abs(y - yl) <= 1.5 for yl in ys)  # outside every lane's own width
    outer = ys[0] - np.sign(ys[1] - ys[0]) * 1.8  # 0.3 m beyond the bus lane's outer border
    pts = np.array([[x, gaps[0]], [x, gaps[1]], [x, ys[0]], [x, outer]])
    assert index.on_drivable(pts).tolist() == [True, True, True, False]
    # A car changing lanes across the strip keeps all four (inset) corners on the road.
    from gp3_ros.core.state import EgoState
    from gp3_ros.rules.infractions import ego_corners

    ego = EgoState(x, gaps[1], 0.1, 5.0, 5.0, 0.0, 0.0, 0.0, 0.0, 4.5, 1.8)
    assert index.on_drivable(ego_corners(ego, 0.5)).all()
    # The BEV road layer is the same area (one definition of road).
    smap = StaticMap.from_net(nets["gaps"], StaticMapConfig(), px_per_m=5.0)
    road = smap.layer("road")
    for px, py in pts:
        col = int(round((px - smap.x_min) * smap.px_per_m - 0.5))
        row = int(round((smap.y_max - py) * smap.px_per_m - 0.5))
        assert bool(road[row, col]) == bool(index.on_drivable(np.array([[px, py]]))[0])


def test_walking_areas_are_cut_from_their_own_junction_only(tmp_path):
    index = RoadIndex.from_net(netgenerate(
        tmp_path / "g.net.xml", "--grid", "--grid.number", "3", "--grid.length", "100",
        "--sidewalks.guess", "--crossings.guess", "--walkingareas"))
    from shapely.geometry import Polygon

    walks = [li for li in index.lanes.values() if li.function == "walkingarea"]
    assert walks
    for li in walks:  # at most the 1 m lane seams reach into a walking area
        w = Polygon(li.shape)
        assert index.drivable.intersection(w).area < 0.25 * w.area, li.id


# ------------------------------------------------------------------ inputs SUMO accepts

def test_compressed_networks_work_everywhere(nets, tmp_path, cache):
    from gp3_ros.observation.static_map import StaticMap, StaticMapConfig

    gz = tmp_path / "stress.net.xml.gz"
    gz.write_bytes(gzip.compress(nets["stress"].read_bytes()))
    town = T.town_from_net(gz)
    plain = T.town_from_net(nets["stress"])
    assert town.name.startswith("stress-") and town.n_edges == plain.n_edges
    assert len(RoadIndex.from_net(gz).lanes) == len(RoadIndex.from_net(nets["stress"]).lanes)
    assert StaticMap.from_net(gz, StaticMapConfig(), px_per_m=2.0).layer("road").any()


def _broken_variants(src: Path, d: Path) -> dict[str, Path]:
    s = src.read_text()
    conns = re.findall(r"<connection [^>]*/>", s)
    c = next(x for x in conns if "via=" in x and "tl=" in x)
    via = re.search(r'via="([^"]+)"', c).group(1)
    internal = next(x for x in conns if x.startswith('<connection from=":'))
    out = {"fromLane '3'": c.replace('fromLane="0"', 'fromLane="3"'),
           "via-lane ':nope_0_0' does not exist": c.replace(f'via="{via}"', 'via=":nope_0_0"'),
           "linkIndex '99'": re.sub(r'linkIndex="\d+"', 'linkIndex="99"', c),
           "leads nowhere": ""}
    paths = {}
    for k, (what, new) in enumerate(out.items()):
        p = d / f"broken{k}.net.xml"
        p.write_text(s.replace(internal if what == "leads nowhere" else c, new, 1))
        paths[what] = p
    p = d / "rejected.net.xml"  # a junction lane list naming a lane that does not exist
    p.write_text(re.sub(r'incLanes="([^" ]+)', r'incLanes="nope_0', s, count=1))
    paths["SUMO rejects it"] = p
    return paths


@pytest.mark.slow
def test_broken_networks_are_one_line_errors_before_libsumo(tmp_path, cache):
    src = netgenerate(tmp_path / "g.net.xml", "--grid", "--grid.number", "3", "--grid.length",
                      "100", "--tls.guess", "true", "--tls.guess.threshold", "40")
    T.town_from_net(src)  # the original is fine
    for what, path in _broken_variants(src, tmp_path).items():
        with pytest.raises(InputError, match=re.escape(what)) as e:
            T.town_from_net(path)
        assert "\n" not in str(e.value) and str(path) in str(e.value)
    env = dict(os.environ, GP3_CACHE=str(cache))
    res = subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "drive", "--net",
                          str(tmp_path / "broken0.net.xml"), "--density", "empty"],
                         capture_output=True, text=True, env=env, cwd=REPO, timeout=120)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_two_maps_with_one_file_name_are_two_towns(nets, tmp_path, cache):
    a, b = tmp_path / "a" / "osm.net.xml", tmp_path / "b" / "osm.net.xml"
    for p, src in ((a, nets["stress"]), (b, nets["tree"])):
        p.parent.mkdir()
        p.write_bytes(src.read_bytes())
    ta, tb = T.town_from_net(a), T.town_from_net(b)
    assert ta.name != tb.name and ta.name.startswith("osm-") and tb.name.startswith("osm-")
    assert T.town_from_net(a).name == ta.name  # stable
    # A path where a town name is expected (the vector env's towns=[...]) is a user network.
    assert T.resolve_town(str(a), None).name == ta.name


# ------------------------------------------------------------------ quiet degradations

@pytest.mark.slow
def test_no_pedestrian_walks_on_a_lane_without_sidewalk(nets, cache):
    from gp3_ros.world.demand import _walkable_edges, make_demand

    town = T.town_from_net(nets["sidewalks"])
    assert town.has_pedestrians
    cfg = dataclasses.replace(T.load_towns_config().demand, calibrate=False, end_s=300.0)
    d = make_demand(town, "regular", 0, cfg)
    safe = _walkable_edges(town.net_path)
    assert not {"n00n01", "n01n00", "n20n21", "n21n20"} & safe  # the fast road: no sidewalk
    import xml.etree.ElementTree as ET

    walks = [w.get("edges", "").split() for w in ET.parse(d.person_routes).getroot().iter("walk")]
    assert walks and all(set(w) <= safe for w in walks)


def test_demand_shortfall_is_reported_and_warned(nets, cache, caplog):
    from gp3_ros.core.paths import cache_dir
    from gp3_ros.world.demand import Demand, _demand_key, make_demand

    d = Demand(Path("v.rou.xml"), Path("p.rou.xml"), 40, 50, "regular", 0,
               measured_vehicles=8.0, measured_pedestrians=49.0)
    assert d.shortfalls() == ["the network holds 8 of the 40 vehicles targeted (20 %)"]
    rep = d.report()
    assert rep["target_vehicles"] == 40 and rep["measured_vehicles"] == 8.0
    assert dataclasses.replace(d, measured_vehicles=39.0).shortfalls() == []
    # make_demand says so on the log, once per demand, when it hands out a short demand (here
    # one already in the cache, as a calibration that fell short leaves it).
    town = T.town_from_net(nets["tree"])
    cfg = T.load_towns_config().demand
    final = cache_dir() / "demand" / _demand_key(town, "regular", 0, cfg)
    final.mkdir(parents=True)
    (final / "v.rou.xml").write_text("<routes/>")
    (final / "p.rou.xml").write_text("<routes/>")
    (final / "demand.json").write_text(json.dumps(d.to_json()))
    with caplog.at_level(logging.WARNING, logger="gp3_ros.demand"):
        make_demand(town, "regular", 0, cfg)
        make_demand(town, "regular", 0, cfg)
    said = [r.getMessage() for r in caplog.records if r.name == "gp3_ros.demand"]
    assert said == [f"demand for {town.name} (regular, seed 0): the network holds 8 of the 40 "
                    f"vehicles targeted (20 %)"]


def test_trajectories_twice_into_one_folder_keep_both_runs(tmp_path):
    from gp3_ros.core.state import AgentArray, EgoState, StopLines, WorldState
    from gp3_ros.world.trajectory_log import (TrajectoryLog, list_trajectory_logs,
                                              load_trajectory_log, write_trajectory_dir)

    def run(seed):
        log = TrajectoryLog(tmp_path, "t", "empty", stride=1)
        for ep in range(2):
            log.begin_episode(seed + ep)
            for k in range(3):
                ego = EgoState(float(k), 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 4.5, 1.8)
                log.record(WorldState(0.1 * k, "t", ego, AgentArray.empty(), AgentArray.empty(),
                                      StopLines.empty(), StopLines.empty()), 0)
            log.end_episode()
        log.close()

    run(10)
    run(20)
    dirs = list_trajectory_logs(tmp_path)
    assert [d.name for d in dirs] == ["ep000000", "ep000001", "ep000002", "ep000003"]
    assert [load_trajectory_log(d)["meta"]["seed"] for d in dirs] == [10, 11, 20, 21]
    with pytest.raises(InputError, match="already there"):
        write_trajectory_dir(dirs[0], {}, {}, replace=False)


# ------------------------------------------------------------------ the commands on --net

@pytest.mark.slow
def test_collect_render_and_env_on_a_user_network(nets, tmp_path, cache):
    env = dict(os.environ, GP3_CACHE=str(cache))

    def gp3(*args):
        return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", *args],
                              capture_output=True, text=True, env=env, cwd=REPO, timeout=300)

    res = gp3("collect", "--net", str(nets["stress"]), "--out", str(tmp_path / "data"),
              "--densities", "empty", "--seeds", "0", "--steps", "60", "--json")
    assert res.returncode == 0, res.stderr[-2000:]
    (unit,) = json.loads(res.stdout)["collected"]
    assert unit["part"] == "test" and unit["unit"].startswith("stress-")  # held out
    assert list((tmp_path / "data" / "test").glob("stress-*_ep000000"))
    res = gp3("render", "--net", str(nets["stress"]), "--density", "empty", "--steps", "5",
              "--out", str(tmp_path / "obs.png"), "--json")
    assert res.returncode == 0, res.stderr[-2000:]
    assert (tmp_path / "obs.png").stat().st_size > 0
    from gp3_ros.env import DrivingEnv

    e = DrivingEnv(town=T.town_from_net(nets["stress"]), density="empty", seed=0)
    try:
        obs, info = e.reset(seed=1)
        for _ in range(5):
            obs, r, term, trunc, info = e.step(np.array([0.3, 0.0], np.float32))
        assert np.isfinite(r)
    finally:
        e.close()


def test_towns_cli_says_where_routes_go(nets, cache, capsys):
    from gp3_ros.cli.main import build_parser

    args = build_parser().parse_args(["towns", "--net", str(nets["stress"]), "--json"])
    assert args.func(args) == 0
    captured = capsys.readouterr()
    (row,) = json.loads(captured.out)["towns"]
    assert row["planning"]["mode"] == "scc" and row["planning"]["planning_edges"] == 14
    assert row["planning"]["vehicle_edges"] == 19 and "strongly connected" in captured.err
