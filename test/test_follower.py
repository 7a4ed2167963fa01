"""The follower expert on a bend tighter than the car can turn: town04's loop on-ramp (issue 25,
item 6). SUMO's lane shape there turns 127 deg and bends at a 3.4 m radius, below the bicycle's
4.0 m (wheelbase 2.8 m, 35 deg); pure pursuit on that shape saturated the steering and left the
junction on the outside (collision_layout at any speed). The follower pursues the route rounded
to a radius the car can drive.

Driven offline: the follower's own ``act``, the world's bicycle model, the mission route over the
ramp's edges and the layout check of the infraction monitor (the box corners, moved
``layout_corner_inset_m`` in, on the drivable area), without SUMO."""

import math
import types

import numpy as np
import pytest

from gp3_ros.agents.autopilot import RouteFollowerAgent, chord_curvature
from gp3_ros.core.state import EgoState
from gp3_ros.rules.config import load_rules_config
from gp3_ros.rules.infractions import ego_corners
from gp3_ros.rules.road_index import RoadIndex
from gp3_ros.rules.route import build_route
from gp3_ros.world.ego_dynamics import BicycleModel, EgoConfig
from gp3_ros.world.towns import resolve_town

RAMP = ["ic0Sa_ic0Na", "ic0_onW"]  # north on the urban link, left onto the loop on-ramp


@pytest.fixture(scope="module")
def ramp():
    index = RoadIndex.from_net(resolve_town("town04", None).net_path)
    return index, build_route(index, RAMP)


def _ego(m: BicycleModel) -> EgoState:
    cx, cy = m.center
    return EgoState(cx, cy, m.yaw, m.v, m.v, 0.0, 0.0, 0.0, 0.0, m.cfg.length, m.cfg.width)


def drive(index, route, speed, v0, s0=100.0, metres=60.0):
    """The follower from arc length ``s0`` at ``v0`` holding ``speed`` for ``metres`` of route;
    returns (corner points off the road per step, speed per step, route arc length per step)."""
    inset = load_rules_config().infractions.layout_corner_inset_m
    m = BicycleModel(EgoConfig(), 0.1)
    p, h = route.point_at(s0), route.heading_at(s0)
    m.reset(float(p[0]), float(p[1]), h, v0)
    world = types.SimpleNamespace(route=route, projection=None, model=m)
    agent = RouteFollowerAgent(world, speed=speed)
    off, v, s = [], [], []
    for _ in range(2000):
        ego = _ego(m)
        last = world.projection
        world.projection = route.project(ego.xy, last.index if last is not None else None)
        m.step(agent.act(types.SimpleNamespace(ego=ego), {}))
        ego = _ego(m)
        off.append(int((~index.on_drivable(ego_corners(ego, inset))).sum()))
        v.append(m.v)
        s.append(world.projection.s)
        if s[-1] > s0 + metres:
            break
    return np.array(off), np.array(v), np.array(s)


@pytest.mark.parametrize("speed", [3.0, 5.0, 7.63, 12.0])
def test_the_follower_stays_on_the_road_through_the_loop_ramp(ramp, speed):
    """At the ramp's SUMO speed limit (7.63 m/s, the traced failure), slower and at v_assigned's
    cap (12 m/s): the bicycle turns on the same circle at any speed, so the path alone keeps
    every corner on the road. (Pursuing the lane shape fails at 3-7.63 m/s; at 12 the longer
    look-ahead cut the corner enough.)"""
    index, route = ramp
    off, _, s = drive(index, route, speed, speed)
    assert s[-1] > 155.0  # through the junction (it spans s ~ 132-150) and onto the ramp
    assert off.max() == 0, f"{off.max()} corners off the road at s = {s[off.argmax()]:.1f}"


def test_the_reference_is_the_route_except_where_it_bends_too_tightly(ramp):
    index, route = ramp
    agent = RouteFollowerAgent(types.SimpleNamespace())
    c = EgoConfig()
    r_min = RouteFollowerAgent.RADIUS_MARGIN * c.wheelbase / math.tan(c.max_steer)
    path, kappa = agent.reference(route, r_min)
    k = max(1, round(RouteFollowerAgent.CURVATURE_CHORD_M / np.median(np.diff(route.s))))
    raw = chord_curvature(route.xy, k)
    assert raw.max() > 1.5 / r_min  # the lane shape is tighter than the car can turn
    assert kappa.max() <= 1.0 / r_min + 1e-9
    assert np.allclose(kappa, chord_curvature(path, k))
    moved = np.hypot(*(path - route.xy).T)
    assert moved.max() < 3.0
    # the link, and the ramp from the bend to where it bends again (s ~ 229, joining the highway)
    straight = (route.s < 120.0) | ((route.s > 165.0) & (route.s < 220.0))
    assert np.array_equal(path[straight], route.xy[straight])
    assert agent.reference(route, r_min)[0] is path  # cached per route
