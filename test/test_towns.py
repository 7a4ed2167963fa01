"""Towns and demand: every recipe builds, reproducibly, and contains what it claims; demand is
seeded, cached and keeps about the target population; bad input gives one-line errors, exit 2."""

from __future__ import annotations

import dataclasses
import json
import multiprocessing as mp
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.world import towns as T
from gp3_ros.world.demand import make_demand, target_counts

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="session")
def town_cache_root(tmp_path_factory):
    """One cache directory for the whole session: every town is built once (about a second)."""
    return tmp_path_factory.mktemp("gp3_cache")


@pytest.fixture()
def town_cache(town_cache_root, monkeypatch):
    """GP3_CACHE pointed at the session's town cache for the requesting test only (a
    session-wide setting would leak into every later test file and make results depend on the
    order of the files)."""
    monkeypatch.setenv("GP3_CACHE", str(town_cache_root))
    return town_cache_root


@pytest.fixture(scope="session")
def built_towns(town_cache_root):
    with pytest.MonkeyPatch.context() as mpatch:
        mpatch.setenv("GP3_CACHE", str(town_cache_root))
        return {name: T.get_town(name) for name in T.TOWN_NAMES}


@pytest.fixture()
def built(built_towns, town_cache):
    """Every town, built once per session, with GP3_CACHE on their cache for this test."""
    return built_towns


def _sumolib_net(town):
    import sumolib

    return sumolib.net.readNet(str(town.net_path), withInternal=True,
                               withPedestrianConnections=True)


def test_config_lists_at_least_five_towns_of_each_kind():
    assert T.DEFAULT_TOWN == "town01" and T.DEFAULT_TOWN in T.TOWN_NAMES
    assert T.TOWN_NAMES == list(T.load_towns_config().towns)
    kinds = {T.load_towns_config().towns[n].kind for n in T.TOWN_NAMES}
    assert len(T.TOWN_NAMES) >= 5 and kinds == {"urban", "highway", "mixed"}


def test_every_town_builds_with_its_stats(built):
    for name, town in built.items():
        assert town.name == name and town.net_path.is_file()
        assert town.net_path.parent.parent == Path(os.environ["GP3_CACHE"]) / "towns"
        assert (town.net_path.parent / "town.json").is_file()
        assert town.n_lanes > 0 and town.lane_km > 0 and town.area_km2 > 0
        w, h = town.size_m
        assert 150 < max(w, h) < 5000
        if town.kind == "urban":
            assert max(w, h) <= 1000  # urban towns stay small for fast simulation
    # A second call returns the cached town without rebuilding.
    again = T.get_town("town01")
    assert again.net_path == built["town01"].net_path
    assert again.net_sha256 == built["town01"].net_sha256


@pytest.mark.slow
def test_builds_are_reproducible(built, tmp_path, monkeypatch):
    monkeypatch.setenv("GP3_CACHE", str(tmp_path))
    for name, town in built.items():
        other = T.get_town(name)
        assert other.net_path != town.net_path
        assert other.net_path.read_bytes() == town.net_path.read_bytes(), name


def test_urban_towns_have_lights_sidewalks_crossings(built):
    for name in ("town01", "town02", "town03", "town04"):
        town = built[name]
        net = _sumolib_net(town)
        assert len(net.getTrafficLights()) > 0, name
        assert town.n_lights == len(net.getTrafficLights())
        crossings = [e for e in net.getEdges(withInternal=True) if e.getFunction() == "crossing"]
        walking = [e for e in net.getEdges(withInternal=True) if e.getFunction() == "walkingarea"]
        assert crossings and walking, name
        sidewalks = drivable = 0
        for e in net.getEdges(withInternal=False):
            for lane in e.getLanes():
                if lane.allows("passenger"):
                    drivable += 1
                    assert not lane.allows("pedestrian"), lane.getID()
                elif lane.allows("pedestrian"):
                    sidewalks += 1
                    assert not lane.allows("bicycle") and not lane.allows("truck")
        assert sidewalks > 0 and drivable == town.n_lanes, name
        assert town.has_pedestrians


def test_town03_mixes_junction_types(built):
    net = _sumolib_net(built["town03"])
    types = [n.getType() for n in net.getNodes()]
    assert types.count("allway_stop") > 0 and types.count("priority_stop") > 0
    assert types.count("traffic_light") > 0 and types.count("priority") > 0
    assert built["town03"].n_stop_junctions == types.count("allway_stop") + types.count(
        "priority_stop")
    lanes = {len(e.getLanes()) for e in net.getEdges(withInternal=False) if e.allows("passenger")}
    assert len(lanes) > 1  # roads of different widths: irregular, not a copy of town01


def test_town03_signals_clear_their_junctions_with_an_all_red(built):
    # its recipe's --tls.allred.time 4: a car caught inside junction 72 by the change waits at
    # its merge's waiting point in the other link's path (test_sumo_merge_waiting_point.py)
    for name, allred in (("town03", True), ("town01", False)):
        for tl in ET.parse(built[name].net_path).getroot().iter("tlLogic"):
            phases = [(p.get("state").lower(), float(p.get("duration"))) for p in tl.iter("phase")]
            clear = [k for k, (state, _) in enumerate(phases) if set(state) == {"r"}]
            assert bool(clear) == allred, (name, tl.get("id"))
            for k in clear:  # after a yellow, for 4 s
                assert phases[k][1] == 4.0 and "y" in phases[k - 1][0], (name, tl.get("id"))


def test_highway_has_ramps_and_no_pedestrians(built):
    town = built["town06"]
    net = _sumolib_net(town)
    ids = [e.getID() for e in net.getEdges(withInternal=False)]
    assert any(i.endswith("-AddedOnRampEdge") for i in ids)  # acceleration lanes (ramps.guess)
    assert any(i.endswith("-AddedOffRampEdge") for i in ids)
    assert town.n_on_ramps >= 3 and town.n_off_ramps >= 3
    assert town.n_lights == 0 and not town.has_pedestrians and town.n_crossings == 0
    for e in net.getEdges(withInternal=False):
        for lane in e.getLanes():
            assert not lane.allows("pedestrian")
    main = [e for e in net.getEdges(withInternal=False) if e.getSpeed() > 25]
    assert max(e.getLaneNumber() for e in main) >= 4
    added = [e for e in net.getEdges(withInternal=False) if e.getID().endswith("-AddedOnRampEdge")]
    base = net.getEdge(added[0].getID().split("-Added")[0])
    assert added[0].getLaneNumber() == base.getLaneNumber() + 1


def test_mixed_town_joins_highway_and_grid(built):
    town = built["town04"]
    net = _sumolib_net(town)
    assert town.n_lights > 0 and town.n_on_ramps > 0 and town.n_off_ramps > 0
    assert town.has_pedestrians
    highway = next(e for e in net.getEdges(withInternal=False) if e.getSpeed() > 25)
    urban = next(e for e in net.getEdges(withInternal=False) if e.getID() == "B1C1")  # inside the grid
    there, _ = net.getShortestPath(highway, urban, vClass="passenger")
    back, _ = net.getShortestPath(urban, highway, vClass="passenger")
    assert there and back


def test_every_town_is_mostly_one_connected_road_network(built):
    """Routes between random edges must exist (the mission planner draws them)."""
    for name, town in built.items():
        net = _sumolib_net(town)
        edges = [e for e in net.getEdges(withInternal=False) if e.allows("passenger")]
        start = edges[0]
        reach = {start}
        todo = [start]
        while todo:
            e = todo.pop()
            for nxt in e.getOutgoing():
                if nxt.allows("passenger") and nxt not in reach:
                    reach.add(nxt)
                    todo.append(nxt)
        assert len(reach) == len(edges), name


def test_unknown_town_and_bad_nets(tmp_path, town_cache):
    with pytest.raises(InputError, match=r"unknown town 'nope' \(known: town01, "):
        T.get_town("nope")
    missing = tmp_path / "missing.net.xml"
    with pytest.raises(InputError, match="missing.net.xml: file does not exist"):
        T.town_from_net(missing)
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge id='a'>")
    with pytest.raises(InputError, match="bad.net.xml: malformed XML") as e:
        T.town_from_net(bad)
    assert "\n" not in str(e.value)
    other = tmp_path / "routes.net.xml"
    other.write_text("<routes/>")
    with pytest.raises(InputError, match="not a SUMO <net>"):
        T.town_from_net(other)
    walk = tmp_path / "walk.net.xml"
    walk.write_text('<net><location convBoundary="0,0,10,10"/><edge id="a" from="x" to="y">'
                    '<lane id="a_0" index="0" allow="pedestrian" speed="1" length="10" '
                    'shape="0,0 10,0"/></edge></net>')
    with pytest.raises(InputError, match="no drivable lanes"):
        T.town_from_net(walk)
    with pytest.raises(InputError, match="exclude each other"):
        T.resolve_town("town01", str(walk))


def test_town_from_user_net_and_resolve(built, tmp_path):
    src = built["town02"].net_path
    user = tmp_path / "mytown.net.xml"
    user.write_bytes(src.read_bytes())
    town = T.town_from_net(user)
    # The name carries the start of the net's hash: two different osm.net.xml never clash.
    assert town.name == f"mytown-{town.net_sha256[:8]}" and town.kind == "custom"
    assert town.n_lights == built["town02"].n_lights and town.lane_km == built["town02"].lane_km
    assert T.resolve_town(None, str(user)).net_path == user.resolve()
    assert T.resolve_town(None, None).name == T.DEFAULT_TOWN
    assert T.resolve_town("town06", None).kind == "highway"


def test_bad_recipe_is_a_config_error_and_leaves_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("GP3_CACHE", str(tmp_path))
    cfg_file = tmp_path / "towns.yaml"
    shipped = (REPO / "config" / "towns.yaml").read_text()
    cfg_file.write_text(shipped.replace('remove_roads: ["B1-C1"]', 'remove_roads: ["B1-Z9"]'))
    cfg = T.load_towns_config(cfg_file)
    with pytest.raises(ConfigError, match="remove_roads 'B1-Z9'"):
        T.get_town("town02", cfg)
    leftovers = [p.name for p in (tmp_path / "towns").iterdir() if not p.name.endswith(".lock")]
    assert leftovers == []
    bad = tmp_path / "bad.yaml"
    bad.write_text(shipped.replace("allway_stop: 0.25", "allway_sotp: 0.25"))
    with pytest.raises(ConfigError, match="junction_mix.allway_sotp is not a SUMO node type"):
        T.load_towns_config(bad)
    bad.write_text(shipped.replace("lanes: 4", "lanes: 40"))
    with pytest.raises(ConfigError, match="lanes = 40 is out of range"):
        T.load_towns_config(bad)


def _build_in_child(args):
    cache, name = args
    os.environ["GP3_CACHE"] = cache
    from gp3_ros.world.towns import get_town

    return get_town(name).net_sha256


@pytest.mark.slow
def test_concurrent_builds_agree(tmp_path):
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        hashes = pool.map(_build_in_child, [(str(tmp_path), "town02")] * 2)
    assert hashes[0] == hashes[1]
    dirs = [p for p in (tmp_path / "towns").iterdir() if p.is_dir()]
    assert len(dirs) == 1 and (dirs[0] / "town.json").is_file()


# ---------------------------------------------------------------------------------- demand

def _count(path: Path, tag: str) -> int:
    return sum(1 for el in ET.parse(path).getroot() if el.tag == tag)


def test_target_counts_follow_the_scaling_rule(built):
    cfg = T.load_towns_config().demand
    t1 = built["town01"]
    assert target_counts(t1, "regular") == (20, 50)  # town01 is the reference town
    assert target_counts(t1, "dense") == (100, 250)
    assert target_counts(t1, "empty") == (0, 0)
    nv, npd = target_counts(built["town03"], "regular")
    assert nv == round(20 * built["town03"].traffic_lane_km / cfg.reference_lane_km)
    assert npd == round(50 * built["town03"].sidewalk_km / cfg.reference_sidewalk_km)
    assert target_counts(built["town06"], "regular")[1] == 0  # no sidewalks on the highway
    # Highway lanes count for less (same time headway at a higher speed).
    assert built["town01"].traffic_lane_km == built["town01"].lane_km
    assert built["town06"].traffic_lane_km < 0.6 * built["town06"].lane_km
    with pytest.raises(InputError, match=r"unknown density 'rush' \(known: empty, regular"):
        target_counts(t1, "rush")


@pytest.mark.slow
def test_demand_is_seeded_cached_and_populated(built, tmp_path, monkeypatch):
    town = built["town02"]
    d = make_demand(town, "regular", 3)
    assert d.vehicle_routes.is_file() and d.person_routes is not None
    assert d.vehicle_routes.parent.parent == Path(os.environ["GP3_CACHE"]) / "demand"
    assert (d.n_vehicles, d.n_pedestrians) == target_counts(town, "regular")
    assert _count(d.vehicle_routes, "vehicle") == d.n_vehicle_trips > d.n_vehicles
    assert _count(d.person_routes, "person") == d.n_person_trips > d.n_pedestrians
    root = ET.parse(d.vehicle_routes).getroot()
    departs = [float(v.get("depart")) for v in root.iter("vehicle")]
    assert departs == sorted(departs) and max(departs) > 0.9 * d.end_s >= 0.9 * 3600
    initial = [v for v in root.iter("vehicle") if v.get("id").startswith("veh0_")]
    assert len(initial) == d.n_vehicles  # the initial population, all present at t = 0
    assert all(float(v.get("depart")) == 0.0 for v in initial)
    for v in root.iter("vehicle"):
        assert v.find("route").get("edges")
    # Same seed in a fresh cache: byte-identical files; another seed: different trips.
    monkeypatch.setenv("GP3_CACHE", str(tmp_path))
    d2 = make_demand(town, "regular", 3)
    assert d2.vehicle_routes != d.vehicle_routes
    assert d2.vehicle_routes.read_bytes() == d.vehicle_routes.read_bytes()
    assert d2.person_routes.read_bytes() == d.person_routes.read_bytes()
    assert d2.measured_vehicles == d.measured_vehicles
    # Another seed: different trips (uncalibrated here only to keep the test short).
    quick = dataclasses.replace(T.load_towns_config().demand, calibrate=False)
    d3 = make_demand(town, "regular", 4, quick)
    assert d3.vehicle_routes.read_bytes() != d.vehicle_routes.read_bytes()
    assert d3.measured_vehicles is None
    # Cached: a second call returns the same files without regenerating.
    mtime = d3.vehicle_routes.stat().st_mtime_ns
    assert make_demand(town, "regular", 4, quick).vehicle_routes.stat().st_mtime_ns == mtime


def _present(net: Path, files: list[Path], end: int, t0: int) -> tuple[float, float]:
    """Mean vehicles running / persons walking over [t0, end] in a plain SUMO run (1 s steps)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        s, p = Path(tmp) / "s.xml", Path(tmp) / "p.xml"
        subprocess.run([str(T.sumo_home() / "bin" / "sumo"), "-n", str(net),
                        "-r", ",".join(map(str, files)), "--end", str(end), "--step-length", "1",
                        "--no-step-log", "--no-warnings", "--time-to-teleport", "-1",
                        "--summary-output", str(s), "--person-summary-output", str(p)],
                       check=True, env=T._sumo_env(), capture_output=True)
        veh = [float(e.get("running")) for e in ET.parse(s).getroot()
               if float(e.get("time")) >= t0]
        ped = [float(e.get("walking")) for e in ET.parse(p).getroot()
               if float(e.get("time")) >= t0]
    return sum(veh) / len(veh), sum(ped) / len(ped)


@pytest.mark.slow
def test_demand_holds_about_the_target_population(built):
    town = built["town02"]
    d = make_demand(town, "regular", 3)
    veh, ped = _present(town.net_path, d.route_files(), end=600, t0=1)
    # From the first seconds on (initial population), through the flow's steady state.
    assert 0.6 * d.n_vehicles <= veh <= 1.4 * d.n_vehicles, veh
    assert 0.6 * d.n_pedestrians <= ped <= 1.4 * d.n_pedestrians, ped
    assert d.measured_vehicles is not None and d.measured_pedestrians is not None


@pytest.mark.slow
def test_empty_and_highway_and_user_net_demand(built, tmp_path):
    empty = make_demand(built["town01"], "empty", 0)
    assert empty.n_vehicles == 0 and empty.person_routes is None
    assert _count(empty.vehicle_routes, "vehicle") == 0
    with pytest.raises(InputError, match="unknown density 'busy'"):
        make_demand(built["town01"], "busy", 0)
    # A user's net without sidewalks: vehicles only (no pedestrians walking on the road).
    subprocess.run([str(T.sumo_home() / "bin" / "netgenerate"), "--grid", "--grid.number=3",
                    "--grid.length=150", "-o", str(tmp_path / "plain.net.xml"), "--no-warnings"],
                   check=True, env=T._sumo_env(), capture_output=True)
    user = T.town_from_net(tmp_path / "plain.net.xml")
    assert not user.has_pedestrians
    cfg = T.load_towns_config().demand
    fast = dataclasses.replace(cfg, calibrate=False, end_s=600.0)
    d = make_demand(user, "regular", 1, fast)
    assert d.person_routes is None and d.n_pedestrians == 0 and d.n_vehicles > 0
    assert _count(d.vehicle_routes, "vehicle") == d.n_vehicle_trips > 0


# ---------------------------------------------------------------------------------- CLI

def _gp3(*args, cache: Path):
    env = dict(os.environ, GP3_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "gp3_ros.cli.main", "towns", *args],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=300)


@pytest.mark.slow
def test_cli_towns_json(built, town_cache):
    res = _gp3("--json", "--build", cache=town_cache)
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)["towns"]
    assert [r["name"] for r in rows] == T.TOWN_NAMES
    by = {r["name"]: r for r in rows}
    assert all(r["built"] for r in rows)
    assert by["town01"]["lights"] == built["town01"].n_lights > 0
    assert by["town03"]["stop_junctions"] > 0 and by["town06"]["on_ramps"] > 0
    assert by["town01"]["demand"]["regular"] == {"vehicles": 20, "pedestrians": 50}
    assert by["town01"]["road_km"] > 0 and by["town01"]["lanes"] > 0
    res = _gp3("--json", "--town", "town02", "--demand", "empty", "--seeds", "2", cache=town_cache)
    assert res.returncode == 0, res.stderr
    (row,) = json.loads(res.stdout)["towns"]
    assert [(g["seed"], g["vehicles"], g["person_routes"]) for g in row["generated"]] == [
        (0, 0, None), (1, 0, None)]
    res = _gp3(cache=town_cache)  # human table on stderr, nothing on stdout
    assert res.returncode == 0 and res.stdout == "" and "town06" in res.stderr


@pytest.mark.slow
def test_cli_towns_bad_input_exit_2(tmp_path, town_cache):
    res = _gp3("--town", "nope", cache=town_cache)
    assert res.returncode == 2 and "unknown town 'nope'" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = _gp3("--net", str(tmp_path / "none.net.xml"), cache=town_cache)
    assert res.returncode == 2 and "does not exist" in res.stderr
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net>")
    res = _gp3("--net", str(bad), "--json", cache=town_cache)
    assert res.returncode == 2 and "malformed XML" in res.stderr and res.stdout == ""
    res = _gp3("--net", str(bad), "--town", "town01", cache=town_cache)
    assert res.returncode == 2
    res = _gp3("--demand", "rush", cache=town_cache)
    assert res.returncode == 2 and "unknown density 'rush'" in res.stderr
    res = _gp3("--demand", "regular", "--seeds", "0", cache=town_cache)
    assert res.returncode == 2 and "--seeds" in res.stderr and "0 must be >= 1" in res.stderr


def test_the_town_cache_setting_stays_with_the_tests_that_ask_for_it(built_towns,
                                                                      town_cache_root):
    # The towns are built (in the session cache) but this test did not ask for that cache:
    # GP3_CACHE must be what it was before, for this and for every later test file.
    assert os.environ.get("GP3_CACHE") != str(town_cache_root)
    assert all(t.net_path.is_file() for t in built_towns.values())


def test_a_tool_past_its_time_limit_is_ended_with_what_it_started(tmp_path):
    """randomTrips.py runs duarouter: a time-out must end both (an orphaned duarouter kept a
    core busy for minutes after its 600 s limit on an 8,000-edge network)."""
    from gp3_ros.world.sumo_tools import TIMED_OUT, run_tool

    pid_file = tmp_path / "child.pid"
    script = f"sleep 60 >/dev/null 2>&1 & echo $! > {pid_file}; wait"
    with pytest.raises(InputError, match=f"demand: sh {TIMED_OUT} 1.0 s"):
        run_tool(["/bin/sh", "-c", script], tmp_path, "demand", 1.0)
    child = int(pid_file.read_text())
    import time

    for _ in range(50):  # the kill is delivered at once; reaping may take a moment
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        with open(f"/proc/{child}/stat") as f:
            if f.read().split()[2] == "Z":
                break
        time.sleep(0.05)
    else:
        raise AssertionError(f"the tool's child {child} is still running")


def test_no_walk_through_a_walking_area_whose_shape_crosses_itself(built, tmp_path):
    """SUMO walks people straight between a walking area's entry and exit points; through a
    self-intersecting shape that path cuts across a turning lane (town03's ``:6_w0``: SUMO's
    driver ran over a person there, issue 22). Such walking areas are not walked."""
    import re

    from gp3_ros.world import demand as D

    assert {":6_w0", ":4_w1"} <= D._unsafe_walking_areas(built["town03"].net_path)  # + concave
    assert not D._unsafe_walking_areas(built["town01"].net_path)
    text = built["town01"].net_path.read_text()
    m = re.search(r'(<edge id="(:[^"]+_w\d+)" function="walkingarea">\s*<lane [^>]*shape=")'
                  r'([^"]+)"', text)
    pts = m.group(3).split()
    bowtie = " ".join([pts[0], pts[2], pts[1], pts[3]] + pts[4:])  # two corners swapped
    net = tmp_path / "bowtie.net.xml"
    net.write_text(text.replace(m.group(0), m.group(1) + bowtie + '"', 1))
    assert D._unsafe_walking_areas(net) == {m.group(2)}
    assert m.group(2) not in D._walkable_edges(net)
    assert m.group(2) in D._walkable_edges(built["town01"].net_path)
    # Walks list only normal edges: none of town03's people crosses a junction of such an area.
    cfg = dataclasses.replace(T.load_towns_config().demand, calibrate=False, end_s=120.0)
    d = make_demand(built["town03"], "regular", 0, cfg)
    bad = {D._junction_of(w) for w in D._unsafe_walking_areas(built["town03"].net_path)}
    ends = D._edge_nodes(built["town03"].net_path)
    walks = [w.get("edges").split() for w in ET.parse(d.person_routes).getroot().iter("walk")]
    assert walks and not any(ends[a] & ends[b] & bad for w in walks for a, b in zip(w, w[1:]))
