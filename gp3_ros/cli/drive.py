"""``gp3 drive``: drive N mission routes with one agent in one town; print the driving metrics.

Episodes run back to back (episode k uses seed ``--seed + k``); each route that ends (arrived,
an infraction, or its time limit) is one record of the CARLA Leaderboard / NoCrash metrics
(``gp3_ros.metrics.driving``). The human table goes to stderr; ``--json`` prints one object
``{"town", "agent", "density", "condition", "seed", "routes": [...], "aggregate": {...}}`` on
stdout. Ctrl-C, or an error in a later route, keeps the routes that finished: they are still
printed (with ``"interrupted": true`` or ``"error": "..."``). ``--condition`` drives under one of
the evaluation conditions (config/evaluation.yaml); ``--routes-file`` replaces the generated
background traffic by the user's own SUMO route files; ``gp3 evaluate`` runs whole suites.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from pathlib import Path

from gp3_ros import agents  # the registry, looked up when the command runs
from gp3_ros.cli.common import (add_json_flag, add_quiet_flag, emit_json, int_range, log,
                                positive_int, progress, seed_int, set_quiet)
from gp3_ros.core.episodes import run_episodes
from gp3_ros.core.errors import Gp3Error, InputError
from gp3_ros.evaluation.config import load_evaluation_config


def register(sub) -> None:
    p = sub.add_parser("drive", help="drive mission routes and print the driving metrics",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default="autopilot", choices=agents.AGENT_NAMES,
                   help="who drives: SUMO's driver model (autopilot), the route follower at "
                        "v_assigned (follower), uniform random actions (random), or a learned "
                        "GP3Net policy (gp3, gp3-no-prediction, gp3-cv, imitation)")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="policy checkpoint for a learned agent (default: its shipped model)")
    p.add_argument("--town", default=None, help="town name (default: town01); see `gp3 towns`")
    p.add_argument("--net", default=None, help="drive on this SUMO .net.xml instead of a town")
    p.add_argument("--density", default=None,
                   help="background traffic: empty, regular or dense (default regular)")
    p.add_argument("--routes-file", dest="routes_files", action="append", default=None,
                   metavar="PATH", help="your own SUMO demand file (.rou.xml: vehicles, trips, "
                   "flows, persons) instead of the generated background traffic (repeatable; "
                   "checked against the network)")
    p.add_argument("--condition", default="nominal",
                   help="driving condition from config/evaluation.yaml (default nominal)")
    p.add_argument("--routes", type=int_range(1, 10**6), default=5,
                   help="number of routes to drive (default 5)")
    p.add_argument("--seed", type=seed_int, default=0, help="first episode seed (default 0)")
    p.add_argument("--config", type=Path, default=None,
                   help="world.yaml overrides (default: the shipped config/world.yaml)")
    p.add_argument("--max-steps", type=positive_int, default=None,
                   help="episode step limit (default: none; each route has its own time limit)")
    p.add_argument("--trajectories", type=Path, default=None,
                   help="also record the trajectory log (agents in sensor range, 0.4 s) here")
    add_json_flag(p)
    add_quiet_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    # deferred: the world, the conditions and the metrics load numpy, shapely and SUMO's tools,
    # which `gp3 --help` (it imports every subcommand module) must not wait for
    from gp3_ros.evaluation.conditions import ConditionLayer
    from gp3_ros.evaluation.runner import one_torch_thread
    from gp3_ros.metrics.driving import aggregate, format_table, route_metrics
    from gp3_ros.world.demand import density_names
    from gp3_ros.world.towns import resolve_town
    from gp3_ros.world.user_demand import USER_DEMAND_LABEL, check_route_files
    from gp3_ros.world.world import DrivingWorld, load_world_config

    set_quiet(args.quiet)
    one_torch_thread()  # one route at a time: a second thread only waits (evaluation.runner)
    cfg = load_world_config(args.config)
    conditions = load_evaluation_config().condition_set
    if args.condition not in conditions:
        raise InputError(f"--condition {args.condition!r} is not known "
                         f"(known: {', '.join(conditions)})")
    layer = ConditionLayer(conditions[args.condition], args.condition)
    # Routes are judged one by one (each has its own time limit, route_timeout_*); the episode
    # length limit is a training device and does not cut routes here unless asked to.
    cfg = layer.world_config(dataclasses.replace(cfg, max_episode_steps=args.max_steps or 10**9))
    town = resolve_town(args.town, args.net)
    route_files: tuple = ()
    if args.routes_files:
        if args.density is not None:
            raise InputError(f"--density {args.density!r} and --routes-file exclude each other "
                             f"(the file is the demand)")
        route_files = check_route_files(args.routes_files, town.net_path)
        args.density = USER_DEMAND_LABEL
    elif args.density is None:
        args.density = "regular"
    elif args.density not in density_names():
        raise InputError(f"--density {args.density!r} is not known "
                         f"(known: {', '.join(density_names())})")
    world = DrivingWorld(cfg, town, args.density, args.seed,
                         ego_driver=agents.agent_driver(args.agent),
                         route_files=route_files or None)
    records: list = []
    error: Gp3Error | Exception | None = None
    interrupted = False
    tlog = None
    bar = progress(range(args.routes), desc=f"drive {town.name} {args.agent}", total=args.routes)
    try:
        agent = agents.make_agent(args.agent, args.seed, world, checkpoint=args.checkpoint)
        if args.trajectories is not None:
            from gp3_ros.world.trajectory_log import TrajectoryLog  # deferred, as above

            tlog = TrajectoryLog(args.trajectories, town.name, args.density, cfg.sensor_range_m,
                                 cfg.log_stride, cfg.step_length)
        _drive(world, agent, layer, args, town.name, records, tlog, bar)
    except KeyboardInterrupt:
        interrupted = True
    except Gp3Error as e:
        if not records:
            raise
        error = e
    except Exception as e:  # keep and print the finished routes, then fail
        if not records:
            raise
        error = e
    finally:
        if hasattr(bar, "close"):
            bar.close()
        if tlog is not None:
            tlog.close()
        world.close()
    agg = aggregate(records)
    log(format_table(records, agg))
    if error is not None:
        log(f"gp3 drive: error after {len(records)} route(s): {type(error).__name__}: {error}")
    if args.json:
        out = {"town": town.name, "agent": args.agent, "density": args.density,
               "condition": args.condition, "seed": args.seed,
               "routes": [route_metrics(r) for r in records], "aggregate": agg}
        if route_files:
            out["route_files"] = [str(f) for f in route_files]
        if interrupted:
            out["interrupted"] = True
        if error is not None:
            out["error"] = f"{type(error).__name__}: {error}"
        emit_json(out)
    if interrupted:
        raise KeyboardInterrupt
    if error is not None:
        return 2 if isinstance(error, Gp3Error) else 1
    return 0


def _drive(world, agent, layer, args, town: str, records: list, tlog, bar) -> None:
    """Drive episodes back to back (episode k: seed ``args.seed + k``) until ``args.routes``
    routes have ended; ``records`` grows as routes end, so whatever stops this loop leaves the
    finished ones there."""
    pbar = getattr(bar, "update", None)
    open_episode = False
    try:
        for ev in run_episodes(world, agent, itertools.count(args.seed), layer):
            if tlog is not None:
                if ev.is_reset:
                    tlog.begin_episode(ev.seed)
                    open_episode = True
                tlog.record(ev.state, world.ego_id)
            for rl in ev.routes:
                if len(records) < args.routes:
                    records.append(rl.to_record(town))
                    if pbar:
                        pbar(1)
            if ev.done and open_episode:
                tlog.end_episode()
                open_episode = False
            if len(records) >= args.routes:
                break
    finally:
        if open_episode:
            tlog.end_episode()
