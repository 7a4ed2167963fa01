"""The world marks a stop sign the ego obeyed (WorldState.stop_signs LIGHT_GREEN), by the rule
that releases v_assigned, so the BEV of the standing car says "go" when the label does."""

import numpy as np
import pytest

from gp3_ros.core.state import LIGHT_GREEN, LIGHT_RED
from gp3_ros.world.world import DrivingWorld


@pytest.fixture(scope="module")
def world():
    w = DrivingWorld(town="town03", density="empty", seed=0, ego_driver="policy")
    yield w
    w.close()


def test_a_stop_sign_turns_done_when_the_ego_stopped_before_it(world):
    for seed in range(40):
        world.reset(seed=seed)
        events = [e for e in world.route.stop_events if e.s > 30.0]
        if events:
            break
    else:
        pytest.fail("no town03 route with a stop sign in 40 seeds")
    ev = events[0]
    route = world.route
    s = ev.s - world.cfg.ego.length / 2.0 - 2.0  # front bumper 2 m before the line
    p = route.point_at(s)
    world.place_ego(p[0], p[1], route.heading_at(s), speed=0.0)
    r = world.step(np.array([-1.0, 0.0]))  # SUMO sees the new pose; the monitor sees the stop
    r = world.step(np.array([-1.0, 0.0]))
    state = r.state.stop_signs.state
    idx = world.index
    same_lane = idx.stop_lane == idx.stop_lane[ev.line]  # one line per link of that lane
    assert np.all(state[same_lane] == LIGHT_GREEN)
    assert np.all(state[~np.isin(idx.stop_lane, idx.stop_lane[world.route.stop_line])]
                  == LIGHT_RED)
    assert r.info["v_assigned"] > 0.0  # released: the label says go as the BEV does
    world.reset(seed=seed)
    assert np.all(world.state.stop_signs.state == LIGHT_RED)  # a new episode: all active
