"""v_assigned hazards: which pedestrians are in the ego's way, and yielding to junction foes."""

import numpy as np
import pytest

from gp3_ros.core.state import LIGHT_GREEN, AgentArray, EgoState
from gp3_ros.rules import load_rules_config
from gp3_ros.rules.assigned_speed import assigned_speed_detail, corridor_gaps
from gp3_ros.rules.route import build_route

CFG = load_rules_config()
EGO_LENGTH = 4.5


def _ego_at(route, s, v=8.0):
    p = route.point_at(s)
    h = route.heading_at(s)
    return EgoState(p[0], p[1], h, v, v, 0.0, 0.0, 0.0, 0.0, EGO_LENGTH, 1.9), route.project(p)


def _agents(xy, yaw=0.0, speed=0.0, length=0.5, width=0.5):
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    n = len(xy)
    return AgentArray(np.arange(n, dtype=np.int64), xy, np.full(n, float(yaw)),
                      np.full(n, float(speed)), np.full(n, float(length)),
                      np.full(n, float(width)))


def _beside(route, s, lateral):
    h = route.heading_at(s)
    return route.point_at(s) + lateral * np.array([-np.sin(h), np.cos(h)])


@pytest.fixture(scope="module")
def east(grid):
    """Eastwards along the grid's bottom row, straight through the signalised T-junction B0:
    sidewalk on the right of the lane, a crossing just before the junction."""
    return build_route(grid, ["A0B0", "B0C0"])


def _detail(grid, route, ego, proj, vehicles=None, pedestrians=None):
    greens = np.full(len(grid.light_lines), LIGHT_GREEN, np.int8)
    return assigned_speed_detail(grid, route, proj, ego,
                                 vehicles if vehicles is not None else AgentArray.empty(),
                                 pedestrians if pedestrians is not None else AgentArray.empty(),
                                 greens, CFG)


def test_pedestrians_at_the_kerb_are_not_in_the_way(grid, east):
    c = CFG.assigned_speed
    ego, proj = _ego_at(east, 40.0)
    free, cause, _ = _detail(grid, east, ego, proj)
    assert cause in ("limit", "turn")
    s_ped = 40.0 + EGO_LENGTH / 2 + 10.0
    # On the sidewalk right of the lane, inside the (wide) pedestrian corridor.
    sidewalk = _agents(_beside(east, s_ped, -2.2))
    assert not grid.pedestrian_exposed(sidewalk.xy)[0]
    assert len(corridor_gaps(east, proj, ego, sidewalk, c.pedestrian_corridor_half_width_m,
                             c.pedestrian_slow_m)) == 1  # the corridor alone would count it
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=sidewalk)
    assert cause != "pedestrian" and v == pytest.approx(free)
    # On the walking area at the corner before the crossing, as people wait for their light.
    corner = None
    for li in grid.lanes.values():
        if li.function == "walkingarea" and li.id.startswith(":B0_w"):
            for s in np.arange(80.0, 95.0, 0.5):
                for lat in (-1.8, -2.2, -2.4):
                    p = _beside(east, s, lat)
                    if np.hypot(*(li.shape - p).T).min() < 1.5 and \
                            not grid.pedestrian_exposed(p[None])[0]:
                        corner = p
                        break
                if corner is not None:
                    break
    assert corner is not None
    ego, proj = _ego_at(east, 65.0)
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=_agents(corner))
    assert cause != "pedestrian"


def test_pedestrians_on_the_carriageway_or_crossing_ahead_hold_the_ego(grid, east):
    c = CFG.assigned_speed
    ego, proj = _ego_at(east, 40.0)
    v_lim = min(east.speed_limit[proj.index + 1], c.v_max_mps)
    on_lane = _agents(_beside(east, 40.0 + EGO_LENGTH / 2 + 10.0 + 0.25, -0.5))
    v, cause, d = _detail(grid, east, ego, proj, pedestrians=on_lane)
    assert cause == "pedestrian" and d == pytest.approx(10.0, abs=1e-6)
    assert v == pytest.approx(v_lim * (10.0 - c.pedestrian_stop_m) /
                              (c.pedestrian_slow_m - c.pedestrian_stop_m))
    # On the crossing in front of the junction, walking across the ego's lane.
    crossing = next(li for li in grid.lanes.values() if li.function == "crossing" and
                    np.abs(li.shape[:, 0] - 94.8).max() < 0.5)
    p = np.array([crossing.shape[0, 0], -1.0])
    assert grid.pedestrian_exposed(p[None])[0]
    ego, proj = _ego_at(east, 75.0)
    v, cause, d = _detail(grid, east, ego, proj, pedestrians=_agents(p, yaw=-np.pi / 2,
                                                                     speed=1.2))
    assert cause == "pedestrian" and 0 < d < 20 and v < v_lim


def test_pedestrians_beside_or_behind_the_ego_do_not_hold_it(grid, east):
    ego, proj = _ego_at(east, 40.0, v=0.0)
    free, _, _ = _detail(grid, east, ego, proj)
    # On the carriageway, level with the ego's front half (negative free gap), 1.6 m to its
    # left: the ego drives past, it does not run into them.
    for ds in (0.5, 1.5, 2.0):
        beside = _agents(_beside(east, 40.0 + ds, 1.6))
        assert grid.pedestrian_exposed(beside.xy)[0]
        v, cause, _ = _detail(grid, east, ego, proj, pedestrians=beside)
        assert cause != "pedestrian" and v == pytest.approx(free), ds
    behind = _agents(_beside(east, 36.0, -0.5))
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=behind)
    assert cause != "pedestrian"
    # The same person 1 m ahead of the bumper holds it.
    ahead = _agents(_beside(east, 40.0 + EGO_LENGTH / 2 + 1.25, 1.6))
    v, cause, _ = _detail(grid, east, ego, proj, pedestrians=ahead)
    assert cause == "pedestrian" and v == 0.0
