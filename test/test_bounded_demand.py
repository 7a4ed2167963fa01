"""Background demand bounded around the ego's routes on large networks (issue 22's scale item):
only the agents within ``demand_region.ego_radius_m`` of the ego's routes enter SUMO, they stay
within it, and networks at or below ``min_edges`` (every shipped town) load the whole demand.

A small generated city stands in for the large one (the threshold is lowered to 0 for it)."""

import dataclasses

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import plan_route
from gp3_ros.world import bounded_demand as B
from gp3_ros.world import towns as T
from gp3_ros.world.demand import make_demand
from gp3_ros.world.sumo_session import get_session, sumo_args
from gp3_ros.world.town_config import load_towns_config
from junction_nets import osm_like_city

RADIUS = 120.0


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    import os

    d = tmp_path_factory.mktemp("small_city")
    old = os.environ.get("GP3_CACHE")
    os.environ["GP3_CACHE"] = str(d / "cache")
    try:
        town = T.town_from_net(osm_like_city(d, edges=320, seed=3))
        cfg = dataclasses.replace(load_towns_config().demand, calibrate=False)
        demand = make_demand(town, "regular", 0, config=cfg)
        yield town, demand
    finally:
        if old is None:
            os.environ.pop("GP3_CACHE", None)
        else:
            os.environ["GP3_CACHE"] = old


def _route_lines(table, routes):
    return [table.lines[table.pos[e]] for r in routes for e in r]


@pytest.mark.slow  # builds and drives a small city (about 15 s)
def test_agents_stay_within_the_radius_of_the_routes(city):
    town, demand = city
    cfg = dataclasses.replace(load_towns_config().demand_region, ego_radius_m=RADIUS,
                              min_edges=0, feed_s=10.0)
    feeder = B.RegionFeeder(demand, town.net_path, cfg)
    index = RoadIndex.from_net(town.net_path)
    rng = np.random.default_rng(4)
    first = plan_route(index, rng, 300.0)
    second = plan_route(index, rng, 300.0, start_edge=first.edges[-1])
    ses = get_session()
    ses.start(sumo_args(town.net_path, feeder.route_files(), 0, 0.2))
    ses.feeder = feeder
    ts = ses.ts
    feeder.cover(ts, [first.edges], ses.time)
    route = shapely.union_all(_route_lines(feeder.table, [first.edges]))
    # every region edge lies within the radius of the route, and the region is not everything
    for e in feeder.region:
        assert feeder.table.lines[feeder.table.pos[e]].distance(route) <= RADIUS + 1e-6
    assert len(feeder.region) < 0.8 * len(feeder.table.ids)
    seen = 0
    for k in range(600):  # 120 s, the region moves to the second route half-way
        if k == 300:
            region_before, fed_before = feeder.region, feeder._n
            feeder.cover(ts, [second.edges], ses.time)
            route = shapely.union_all(_route_lines(feeder.table, [second.edges]))
        ses.step()
        if k % 20:
            continue
        # an agent fed for the first region may still be finishing its run there for a while
        # after the move; every agent is on an edge of a region it was fed for
        regions = [feeder.region] if k < 300 else [region_before, feeder.region]
        for v in ts.vehicle.getIDList():
            road = ts.vehicle.getRoadID(v)
            if road and not road.startswith(":"):
                seen += 1
                assert any(road in r for r in regions), (v, road)
        for p in ts.person.getIDList():
            road = ts.person.getRoadID(p)
            if road and not road.startswith(":"):
                seen += 1
                assert any(road in r for r in regions), (p, road)
    assert seen > 50 and feeder.added_vehicles > 10 and feeder.added_persons > 10
    # and long after the move nobody is left far from the second route but people fed before
    # the move, still walking their run through the first region (a walk of several hundred
    # metres takes minutes)
    for _ in range(900):
        ses.step()
    agents = [(v, ts.vehicle.getPosition(v), ts.vehicle.getRoadID(v), False)
              for v in ts.vehicle.getIDList()] + \
        [(p, ts.person.getPosition(p), ts.person.getRoadID(p), True)
         for p in ts.person.getIDList()]
    assert agents
    longest = float(feeder.table.length.max())
    for aid, xy, road, person in agents:
        if shapely.Point(xy).distance(route) <= RADIUS + longest:
            continue
        assert person and int(aid.rsplit(".", 1)[1]) <= fed_before, (aid, road)
        assert road.startswith(":") or road in region_before, (aid, road)
    ses.close()


@pytest.mark.slow  # shares the small city
def test_the_whole_demand_would_reach_beyond_the_radius(city):
    # the check above can fail: the unbounded demand has agents on edges outside the region
    town, demand = city
    cfg = dataclasses.replace(load_towns_config().demand_region, ego_radius_m=RADIUS,
                              min_edges=0)
    feeder = B.RegionFeeder(demand, town.net_path, cfg)
    index = RoadIndex.from_net(town.net_path)
    first = plan_route(index, np.random.default_rng(4), 300.0)
    region = feeder.region_of([first.edges])
    outside = sum(1 for a in feeder.initial if a.edges[0] not in region)
    assert outside > 0.3 * len(feeder.initial)


@pytest.mark.slow  # shares the small city
def test_small_networks_load_the_whole_demand(city):
    town, demand = city
    assert B.region_feeder(town, demand) is None  # 320 edges <= min_edges (2000)
    assert not B.applies(T.get_town("town01"))
    assert B.applies(town, dataclasses.replace(load_towns_config().demand_region, min_edges=0))


def test_runs_cut_a_route_at_the_region_border():
    assert B._runs(["a", "b", "c", "d", "e"], {"b", "c", "e"}) == [(1, 3), (4, 5)]
    assert B._runs(["a"], set()) == []
