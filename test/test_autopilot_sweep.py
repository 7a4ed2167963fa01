"""No collision is charged to SUMO's own driver (issue 22): a few routes of the sweeps (``gp3
drive --agent autopilot --routes N --density regular --seed 0 / 50`` on sumolib's RiLSA networks
and the generated towns, and the comparison suite; docs/world.md), those that collided before
their cause was fixed among them: town04's second route (a merge's 8 cm corner graze,
``vehicle_contact_tolerance_m``), RiLSA 2's first at seed 50 (a car slid sideways at rest) and
town02's dense route 7 (a car leaving a bend), town03's route 9 (a person SUMO reports past its
walking area)."""

from pathlib import Path

import pytest

import sumo
from gp3_ros.agents.autopilot import AutopilotAgent
from gp3_ros.rules.infractions import COLLISION_KINDS
from gp3_ros.world.world import DrivingWorld

RILSA = Path(sumo.SUMO_HOME) / "tools" / "sumolib" / "scenario" / "scenarios"


def _routes(town, n_routes, seed=0, max_steps=4000, density="regular"):
    """The route logs of ``n_routes`` autopilot routes, episodes back to back from ``seed``, as
    ``gp3 drive`` drives them."""
    world = DrivingWorld(town=town, density=density, seed=seed, ego_driver="sumo")
    logs = []
    try:
        episode = seed
        while len(logs) < n_routes:
            agent = AutopilotAgent(episode)
            state = world.reset(seed=episode)
            agent.reset(state)
            info = {}
            for _ in range(max_steps):
                r = world.step(agent.act(state, info))
                state, info = r.state, r.info
                if r.terminated or r.truncated:
                    break
            logs += world.route_logs
            episode += 1
        return logs[:n_routes]
    finally:
        world.close()


@pytest.mark.slow
@pytest.mark.parametrize("town, n_routes, seed, density", [
    ("town04", 2, 0, "regular"),
    (str(RILSA / "RealWorld" / "RiLSA_example1" / "rilsa1.net.xml"), 2, 0, "regular"),
    # a car SUMO's sublane model slid sideways at rest, its angle turned 34 degrees
    (str(RILSA / "RealWorld" / "RiLSA_example2" / "rilsa2.net.xml"), 1, 50, "regular"),
    # a car leaving a bend (the comparison suite's dense route 7): its box follows the curve
    ("town02", 1, 7, "dense"),
    # the comparison suite's route 9: a person waiting at junction 348 whom SUMO reports past
    # the walking area's kerb, in the right-turn lane the ego takes
    ("town03", 1, 9, "regular"),
])
def test_the_autopilot_is_charged_no_collision(town, n_routes, seed, density):
    logs = _routes(town, n_routes, seed, density=density)
    hits = [(i, inf.kind, inf.detail) for i, log in enumerate(logs) for inf in log.infractions
            if inf.kind in COLLISION_KINDS]
    assert hits == []
    assert all(log.ended_by in ("arrived", "timeout", "episode_limit") for log in logs)


@pytest.mark.slow
def test_the_autopilot_on_a_dual_right_turn_stays_on_route():
    # town03, comparison route 6 (episode 6): SUMO's driver takes the outer lane of the dual
    # right turn at junction 216 (:216_4_1, up to 4.8 m from the inner :216_4_0 the route
    # follows); it was judged 3.5 m off route at the bend's vertex (issue 22).
    (log,) = _routes("town03", 1, seed=6)
    assert log.infractions == [] and log.ended_by == "arrived"
