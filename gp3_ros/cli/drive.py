"""``gp3 drive``: drive N mission routes (SUMO autopilot, random actions or the route follower);
print the driving metrics.

Episodes run back to back (episode k uses seed ``--seed + k``); each route that ends (arrived,
an infraction, or its time limit) is one record of the CARLA Leaderboard / NoCrash metrics
(``gp3_ros.metrics.driving``). The human table goes to stderr; ``--json`` prints one object
``{"town", "agent", "density", "seed", "routes": [...], "aggregate": {...}}`` on stdout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gp3_ros.cli.common import add_json_flag, emit_json, log


def register(sub) -> None:
    p = sub.add_parser("drive", help="drive mission routes and print the driving metrics",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default="autopilot", choices=["autopilot", "random", "follower"],
                   help="who drives: SUMO's driver model (autopilot), uniform random actions, or "
                        "follower (pure pursuit on the route at v_assigned through our bicycle "
                        "model)")
    p.add_argument("--town", default=None, help="town name (default: town01); see `gp3 towns`")
    p.add_argument("--net", default=None, help="drive on this SUMO .net.xml instead of a town")
    p.add_argument("--density", default="regular",
                   help="background traffic: empty, regular or dense (default regular)")
    p.add_argument("--routes", type=int, default=5, help="number of routes to drive (default 5)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--config", type=Path, default=None,
                   help="world.yaml overrides (default: the shipped config/world.yaml)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="episode step limit (default: none; each route has its own time limit)")
    p.add_argument("--trajectories", type=Path, default=None,
                   help="also record the trajectory log (agents in sensor range, 0.4 s) here")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import dataclasses

    from gp3_ros.agents.autopilot import AGENT_DRIVERS, make_agent
    from gp3_ros.cli.common import progress
    from gp3_ros.core.errors import InputError
    from gp3_ros.metrics.driving import aggregate, format_table, route_metrics
    from gp3_ros.world.demand import density_names
    from gp3_ros.world.towns import resolve_town
    from gp3_ros.world.world import DrivingWorld, load_world_config

    if args.routes < 1:
        raise InputError(f"--routes {args.routes} must be >= 1")
    cfg = load_world_config(args.config)
    if args.max_steps is not None and args.max_steps < 1:
        raise InputError(f"--max-steps {args.max_steps} must be >= 1")
    # Routes are judged one by one (each has its own time limit, route_timeout_*); the episode
    # length limit is a training device and does not cut routes here unless asked to.
    cfg = dataclasses.replace(cfg, max_episode_steps=args.max_steps or 10**9)
    town = resolve_town(args.town, args.net)
    if args.density not in density_names():
        raise InputError(f"--density {args.density!r} is not known "
                         f"(known: {', '.join(density_names())})")
    world = DrivingWorld(cfg, town, args.density, args.seed,
                         ego_driver=AGENT_DRIVERS[args.agent])
    agent = make_agent(args.agent, args.seed, world)
    tlog = None
    if args.trajectories is not None:
        from gp3_ros.world.trajectory_log import TrajectoryLog

        tlog = TrajectoryLog(args.trajectories, town.name, args.density, cfg.sensor_range_m,
                             cfg.log_stride, cfg.step_length)
    records = []
    bar = progress(range(args.routes), desc=f"drive {town.name} {args.agent}", total=args.routes)
    pbar = getattr(bar, "update", None)
    episode = 0
    try:
        while len(records) < args.routes:
            seed = args.seed + episode
            episode += 1
            state = world.reset(seed=seed)
            agent.reset(state)
            if tlog is not None:
                tlog.begin_episode(seed)
                tlog.record(state, world.ego_id)
            info: dict = {}
            taken = 0
            while len(records) < args.routes:
                r = world.step(agent.act(state, info))
                state, info = r.state, r.info
                if tlog is not None:
                    tlog.record(state, world.ego_id)
                for rl in world.route_logs[taken:]:
                    if len(records) < args.routes:
                        records.append(rl.to_record(town.name))
                        if pbar:
                            pbar(1)
                taken = len(world.route_logs)
                if r.terminated or r.truncated:
                    break
            if tlog is not None:
                tlog.end_episode()
    finally:
        if hasattr(bar, "close"):
            bar.close()
        if tlog is not None:
            tlog.close()
        world.close()
    agg = aggregate(records)
    log(format_table(records, agg))
    if args.json:
        emit_json({"town": town.name, "agent": args.agent, "density": args.density,
                   "seed": args.seed, "routes": [route_metrics(r) for r in records],
                   "aggregate": agg})
    return 0
