"""The town03 seed-50 collision of SUMO's own driver (issue 22, docs/world.md "No collision charged
to SUMO's driver"), reduced to plain SUMO: at junction 72 two signalised links merge into lane
579_1, and netconvert puts the waiting point of each (its internal junction) at the merge point
itself, while the two turning lanes run within a car's width of each other for the last 4-5 m
before it. A car that waits there (caught inside the junction by the light change, yielding to
the other link's new green) stands in the other link's path, and SUMO's driver on that link,
which takes the conflict at the merge point, drives into it at full speed. No code of ours is
involved: libsumo, the town03 network, two cars. If a SUMO release changes this, the docs'
explanation no longer holds and this test says so."""

import os

import pytest

from gp3_ros.world.towns import get_town

MERGE_LANE, MERGE_LENGTH = ":72_1_0", 24.92  # veh_19's lane, merge point at its end


def _drive_past_a_car_standing_at(front_pos: float) -> tuple | None:
    """(lane, position) of SUMO's first collision of a car driving -624 -> 579 on green past
    a car standing on :72_1_0 with its front at ``front_pos``; None without a collision."""
    import libsumo as ts
    import sumo

    net = get_town("town03").net_path
    ts.start([os.path.join(sumo.SUMO_HOME, "bin", "sumo"), "-n", str(net), "--step-length",
              "0.1", "--no-step-log", "--no-warnings", "--collision.action", "warn",
              "--collision.check-junctions", "true", "--collision.mingap-factor", "0",
              "--time-to-teleport", "-1", "--begin", "0"])
    try:
        ts.vehicletype.setImperfection("DEFAULT_VEHTYPE", 0.0)
        ts.route.add("waits", ["-580", "579"])
        ts.route.add("drives", ["-624", "579"])
        ts.vehicle.add("w", "waits", departPos="140", departSpeed="0")
        ts.simulationStep()
        ts.vehicle.moveTo("w", MERGE_LANE, front_pos)
        ts.vehicle.setSpeedMode("w", 0)
        ts.vehicle.add("e", "drives", departPos="60", departSpeed="0")
        n = len(ts.trafficlight.getRedYellowGreenState("72"))
        green_for_e = "".join("G" if i == 9 else "r" for i in range(n))  # link 9: -624 -> 579
        for _ in range(300):
            ts.trafficlight.setRedYellowGreenState("72", green_for_e)
            ts.vehicle.setSpeed("w", 0.0)
            ts.simulationStep()
            for c in ts.simulation.getCollisions():
                if {c.collider, c.victim} == {"e", "w"}:
                    return c.lane, round(ts.vehicle.getLanePosition("e"), 1)
            if "e" not in ts.vehicle.getIDList():
                return None
        return None
    finally:
        ts.close()


@pytest.mark.slow  # builds town03 where the cache lacks it
def test_sumo_drives_into_a_car_at_the_merge_waiting_point():
    # the episode: veh_19 stood with its front at 23.93 m; SUMO's driver hit it at 11.8 m along
    # :72_9_0, as here
    assert _drive_past_a_car_standing_at(23.93) == (":72_9_0", 11.8)
    # 5 m before the merge point the two paths are apart: no collision
    assert _drive_past_a_car_standing_at(MERGE_LENGTH - 5.0) is None
