"""Where SUMO's own drivers touch SUMO's own people: a plain SUMO run of a demand, no ego, each
vehicle-person pair on a junction's pedestrian lanes judged by the ego's collision rule
(``gp3_ros.rules.infractions.pedestrians_hit``: a person is a disc, hit by the full box on a
crossing, by the box less ``pedestrian_kerb_inset_m`` at the kerb; one SUMO reports beyond its
walking area is judged on it, ``onto_walking_area``, unless ``--raw-positions``).

SUMO's drivers yield to people on a crossing, not to people beside it, and SUMO places people
where its drivers' bodies pass: waiting at a crossing's end on the kerb line that a turning
car's body (SUMO's box: its front position and the chord to its rear) sweeps over (town03
junction 72: people at the end of ``:72_c0`` 0.4-0.7 m inside the right-turning car), or walking
a corner's walking area along a path that leaves it over the turning lane (the grid towns'
corners). By SUMO's reported positions an ego driven there as SUMO drives was charged such a
contact; judged on the walking area, what is left are people on crossings (docs/world.md, "No
collision charged to SUMO's driver").

    python -m studies.pedestrian_cover NET ROUTES [ROUTES ...] [--seconds 3600] [--raw-positions]
        [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def charged_covers(net: str | Path, route_files: list[str | Path], seconds: float, seed: int = 0,
                   extra: tuple[str, ...] = (), raw_positions: bool = False) -> list[dict]:
    """Vehicle-person pairs the ego's collision rule would charge, over ``seconds`` of SUMO
    running the demand in ``route_files`` on ``net`` (libsumo, in this process): one dict per
    pair (its deepest moment) with ``vehicle``, ``person``, ``person_lane``, ``vehicle_lane``,
    ``vehicle_speed``, ``t``, ``xy``, ``depth_m`` (the person's centre inside the vehicle's
    box), sorted by time. Only people on junction lanes (crossings, walking areas) count; one
    on a walking area is where the rule puts it on that area (``infractions.onto_walking_area``)
    unless ``raw_positions`` (SUMO's reported position)."""
    import libsumo as ts

    from gp3_ros.rules.config import load_rules_config
    from gp3_ros.rules.infractions import onto_walking_area, pedestrians_hit
    from gp3_ros.rules.road_index import RoadIndex
    from gp3_ros.world.sumo_session import sumo_angle_to_yaw, sumo_args
    from gp3_ros.world.sumo_tools import sumo_home

    rules = load_rules_config().infractions
    lane_infos = RoadIndex.from_net(net).lanes
    min_size, inset = rules.pedestrian_min_size_m, rules.pedestrian_kerb_inset_m
    ts.start([str(sumo_home() / "bin" / "sumo"), *sumo_args(net, route_files, seed, extra=extra)])
    pairs: dict[tuple[str, str], dict] = {}
    try:
        for _ in range(int(round(seconds / ts.simulation.getDeltaT()))):
            ts.simulationStep()
            pids = ts.person.getIDList()
            vids = ts.vehicle.getIDList()
            if not pids or not vids:
                continue
            lanes = [ts.person.getLaneID(p) for p in pids]
            on_junction = [i for i, ln in enumerate(lanes) if ln.startswith(":")]
            if not on_junction:
                continue
            pxy = np.array([ts.person.getPosition(pids[i]) for i in on_junction])
            if not raw_positions:  # as the ego's rule judges them
                for k, i in enumerate(on_junction):
                    li = lane_infos.get(lanes[i])
                    if li is not None and li.function == "walkingarea":
                        pxy[k] = onto_walking_area(pxy[k], li.shape, 0.5 * li.width)
            radii = np.array([0.5 * max(ts.person.getLength(pids[i]),
                                        ts.person.getWidth(pids[i]), min_size)
                              for i in on_junction])
            # ':J_w0_0' a walking area (the kerb), ':J_c0_0' a crossing (exposed)
            kerb = np.array([lanes[i].rsplit("_", 2)[1].startswith("w") for i in on_junction])
            vxy = np.array([ts.vehicle.getPosition(v) for v in vids])  # front bumpers
            reach = 6.0 + min_size  # a car's half length and width and a person's, at most
            near_any = (np.abs(vxy[:, None, :] - pxy[None, :, :]).max(-1) < reach).any(1)
            for vi in np.flatnonzero(near_any):
                v = vids[vi]
                yaw = float(sumo_angle_to_yaw(ts.vehicle.getAngle(v)))
                length, width = ts.vehicle.getLength(v), ts.vehicle.getWidth(v)
                centre = vxy[vi] - 0.5 * length * np.array([np.cos(yaw), np.sin(yaw)])
                hit = pedestrians_hit(centre, yaw, length, width, pxy, radii, kerb, inset)
                for j in np.flatnonzero(hit):
                    rel = pxy[j] - centre
                    lon = rel[0] * np.cos(yaw) + rel[1] * np.sin(yaw)
                    lat = -rel[0] * np.sin(yaw) + rel[1] * np.cos(yaw)
                    depth = float(min(0.5 * length - abs(lon), 0.5 * width - abs(lat)))
                    p = pids[on_junction[j]]
                    old = pairs.get((v, p))
                    if old is None or depth > old["depth_m"]:
                        pairs[(v, p)] = {
                            "vehicle": v, "person": p, "person_lane": lanes[on_junction[j]],
                            "vehicle_lane": ts.vehicle.getLaneID(v),
                            "vehicle_speed": round(ts.vehicle.getSpeed(v), 2),
                            "t": round(ts.simulation.getTime(), 1),
                            "xy": [round(float(c), 2) for c in pxy[j]],
                            "depth_m": round(depth, 3)}
    finally:
        ts.close()
    return sorted(pairs.values(), key=lambda e: (e["t"], e["vehicle"], e["person"]))


def junction_of_lane(lane: str) -> str:
    """``':J_c0_0'`` / ``':J_w1_0'`` -> ``'J'`` (junction ids may contain underscores)."""
    return lane[1:].rsplit("_", 2)[0]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.pedestrian_cover",
                                 description="vehicle-person pairs of SUMO's own agents that "
                                             "the ego's collision rule would charge")
    ap.add_argument("net")
    ap.add_argument("routes", nargs="+")
    ap.add_argument("--seconds", type=float, default=3600.0, help="simulated seconds")
    ap.add_argument("--seed", type=int, default=0, help="SUMO's --seed")
    ap.add_argument("--sumo-option", action="append", default=[], metavar="OPT=VALUE",
                    help="an extra SUMO option, e.g. --sumo-option=--pedestrian.model=striping")
    ap.add_argument("--raw-positions", action="store_true",
                    help="judge people on walking areas at SUMO's reported position, not where "
                         "the ego's rule puts them on the area")
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    a = ap.parse_args(argv)
    for path in (a.net, *a.routes):
        if not Path(path).is_file():
            print(f"pedestrian_cover: error: {path}: no such file", file=sys.stderr)
            return 2
    events = charged_covers(a.net, a.routes, a.seconds, a.seed,
                            tuple(x for o in a.sumo_option for x in o.split("=", 1)),
                            raw_positions=a.raw_positions)
    by_junction: dict[str, int] = {}
    for e in events:
        j = junction_of_lane(e["person_lane"])
        by_junction[j] = by_junction.get(j, 0) + 1
    out = {"net": a.net, "seconds": a.seconds, "seed": a.seed,
           "raw_positions": a.raw_positions, "pairs": len(events),
           "by_junction": dict(sorted(by_junction.items(), key=lambda kv: (-kv[1], kv[0]))),
           "events": events}
    print(json.dumps(out, indent=None if a.json else 1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
