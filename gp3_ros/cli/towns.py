"""``gp3 towns``: list the SUMO towns (built ones with their measured contents), build them all.

Without ``--build`` only towns already in the cache show their figures (building is cheap but
writes to the cache); ``--net PATH`` describes a user's network instead, with the same checks the
other commands apply to ``--net``.
"""

from __future__ import annotations

import argparse

from gp3_ros.cli.common import add_json_flag, emit_json, log, progress


def register(sub) -> None:
    parser = sub.add_parser(
        "towns", help="list the SUMO towns; --build builds them",
        description="List the towns built from config/towns.yaml: kind, size, traffic lights, "
                    "stop junctions, lanes, km of road and the background-traffic counts per "
                    "density. Tables go to stderr; --json prints {\"towns\": [...]} on stdout.")
    parser.add_argument("--build", action="store_true",
                        help="build every town that is not cached yet (progress on stderr)")
    parser.add_argument("--town", metavar="NAME", default=None,
                        help="only this town (one of config/towns.yaml)")
    parser.add_argument("--net", metavar="PATH", default=None,
                        help="describe a user's SUMO .net.xml instead of the shipped towns")
    parser.add_argument("--config", metavar="PATH", default=None,
                        help="town recipes to use instead of the shipped config/towns.yaml")
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _row(town, demand_cfg) -> dict:
    from gp3_ros.world.demand import target_counts

    row = {"name": town.name, "built": True}
    d = town.to_json()
    w, h = town.size_m
    row.update({
        "kind": town.kind, "description": town.description,
        "size_m": [round(w, 1), round(h, 1)], "area_km2": town.area_km2,
        "lights": town.n_lights, "stop_junctions": town.n_stop_junctions,
        "allway_stop": town.n_allway_stop, "priority_stop": town.n_priority_stop,
        "junctions": town.n_junctions, "lanes": town.n_lanes, "road_km": town.road_km,
        "lane_km": town.lane_km, "sidewalk_km": town.sidewalk_km,
        "crossings": town.n_crossings, "on_ramps": town.n_on_ramps,
        "off_ramps": town.n_off_ramps, "pedestrians": town.has_pedestrians,
        "net_path": d["net_path"],
        "demand": {name: dict(zip(("vehicles", "pedestrians"),
                                  target_counts(town, name, demand_cfg)))
                   for name in demand_cfg.densities},
    })
    return row


def _table(rows: list[dict]) -> str:
    cols = [("name", "town"), ("kind", "kind"), ("size", "size m"), ("lights", "lights"),
            ("stop_junctions", "stops"), ("lanes", "lanes"), ("road_km", "road km"),
            ("sidewalk_km", "walk km"), ("ramps", "ramps"), ("regular", "regular v/p"),
            ("description", "description")]
    lines = []
    for r in rows:
        if not r["built"]:
            lines.append({"name": r["name"], "kind": r.get("kind", ""),
                          "description": "(not built: gp3 towns --build)"})
            continue
        reg = r["demand"].get("regular", {})
        lines.append({**r, "size": f"{r['size_m'][0]:.0f}x{r['size_m'][1]:.0f}",
                      "ramps": f"{r['on_ramps']}/{r['off_ramps']}",
                      "regular": f"{reg.get('vehicles', 0)}/{reg.get('pedestrians', 0)}"})
    widths = {k: max(len(h), *(len(str(l.get(k, ""))) for l in lines)) for k, h in cols}
    out = ["  ".join(h.ljust(widths[k]) for k, h in cols)]
    for l in lines:
        out.append("  ".join(str(l.get(k, "")).ljust(widths[k]) for k, _ in cols).rstrip())
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    from gp3_ros.core.errors import InputError
    from gp3_ros.world import towns as T

    cfg = T.load_towns_config(args.config)
    if args.net is not None:
        if args.town is not None or args.build:
            raise InputError("--net describes one user network; it excludes --town and --build")
        town = T.town_from_net(args.net)
        rows = [_row(town, cfg.demand)]
    else:
        names = list(cfg.towns)
        if args.town is not None:
            if args.town not in cfg.towns:
                raise InputError(f"--town: unknown town {args.town!r} (known: {', '.join(names)})")
            names = [args.town]
        rows = []
        for name in progress(names, desc="building towns", disable=not args.build):
            if args.build:
                town = T.get_town(name, cfg)
            else:
                town = T.cached_town(name, cfg)
            if town is None:
                rows.append({"name": name, "built": False, "kind": cfg.towns[name].kind,
                             "description": cfg.towns[name].description})
            else:
                rows.append(_row(town, cfg.demand))
    if args.json:
        emit_json({"towns": rows})
    else:
        log(_table(rows))
    return 0
