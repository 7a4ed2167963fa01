"""``gp3 stack``: drive mission routes with the ROS 2 node stack, every node its own process.

Starts sim_bridge_node, trajectory_prediction_node, future_mask_node, planner_node (and
recorder_node with ``--record``) as separate processes talking over DDS, drives ``--routes``
routes with a shipped policy in lockstep (or ``--mode realtime``), stops every node cleanly
(Ctrl-C too: the routes finished so far are kept and the recording is closed) and prints the
per-route metrics table; ``--json`` prints the same object as ``gp3 drive``
(``{"town", "agent", "density", "seed", "routes": [...], "aggregate": {...}}``) plus ``record``,
``mode``, ``run_dir`` (the nodes' logs and parameter file), ``commands`` (steps that got their
own command), ``deadline_misses`` (realtime: steps taken without it), ``node_events`` (every
node exit and respawn during the run: node, exit code or signal, sim time, wall time; also in
``run_dir/node_events.json``) and ``lost``. A node's exit is reported on stderr at once; a node
with ``respawn`` in config/nodes.yaml starts again. The exit code is 1 when the run lost something
it was asked for (a recording with a missing span, a planner that never drove, a node that stayed
down). ``--compose`` runs every node in one process and one executor (a component container).
Episode k uses seed ``--seed + k``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gp3_ros.agents import POLICY_AGENTS
from gp3_ros.cli.common import (add_json_flag, emit_json, float_range, log, non_negative_int,
                                positive_int, seed_int)
from gp3_ros.core.errors import InputError
from gp3_ros.core.paths import cache_dir


def register(sub) -> None:
    p = sub.add_parser("stack", help="drive routes with the ROS 2 nodes as separate processes",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--agent", default="gp3", choices=list(POLICY_AGENTS),
                   help="the shipped policy the planner drives with (default gp3)")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="drive with this policy checkpoint instead of the shipped model")
    p.add_argument("--town", default=None, help="town name (default: town01); see `gp3 towns`")
    p.add_argument("--net", default=None, help="drive on this SUMO .net.xml instead of a town")
    p.add_argument("--density", default="regular", choices=["empty", "regular", "dense"],
                   help="background traffic (default regular)")
    p.add_argument("--routes", type=positive_int, default=5,
                   help="number of routes to drive (default 5)")
    p.add_argument("--seed", type=seed_int, default=0, help="first episode seed (default 0)")
    p.add_argument("--max-steps", type=non_negative_int, default=0,
                   help="also stop after this many steps in all (default 0: no limit)")
    p.add_argument("--mode", default="lockstep", choices=["lockstep", "realtime"],
                   help="lockstep: the world waits for each command (reproducible, default); "
                        "realtime: 10 Hz wall clock, latest command")
    p.add_argument("--record", type=Path, default=None,
                   help="record the contract's topics to this .mcap file, or to a rosbag2 bag "
                        "directory (a path without .mcap: metadata.yaml and its split files)")
    rec = p.add_argument_group("recording (as ros2 bag record; defaults: config/nodes.yaml)")
    rec.add_argument("--compression", choices=["zstd", "lz4", "none"], default=None,
                     help="chunk compression (default zstd)")
    rec.add_argument("--topics", nargs="+", default=None, metavar="REGEX",
                     help="record only topics matching these regular expressions")
    rec.add_argument("--exclude", default=None, metavar="REGEX",
                     help="do not record topics matching this regular expression")
    rec.add_argument("--max-bag-size", type=non_negative_int, default=None, metavar="BYTES",
                     help="split a bag directory into a new file at this size (0: never)")
    rec.add_argument("--max-bag-duration", type=float_range(0.0), default=None,
                     metavar="SECONDS", help="split a bag directory into a new file after this "
                     "much recorded time (0: never)")
    p.add_argument("--lag-steps", type=non_negative_int, default=None,
                   help="the run's prediction.lag_steps (default: the policy's observation "
                        "config's, 0 for the shipped ones; 1: O_f on a prediction step draws "
                        "the previous prediction, so the new one is made off the command's "
                        "critical path; docs/ros.md)")
    p.add_argument("--nodes-config", type=Path, default=None,
                   help="nodes.yaml overrides (default: the shipped config/nodes.yaml)")
    p.add_argument("--compose", action="store_true",
                   help="every node in one process and one executor (like a component "
                        "container) instead of one process each")
    p.add_argument("--run-dir", type=Path, default=None,
                   help="where the nodes' logs and parameter file go (default: a new folder "
                        "under the gp3 cache)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy imports stay inside run: `gp3 --help` imports every subcommand module
    from gp3_ros.metrics.driving import RouteRecord, aggregate, format_table, route_metrics
    from gp3_ros.nodes.launcher import run_stack, tail
    from gp3_ros.world.towns import resolve_town

    recorder = {k: v for k, v in (("compression", args.compression), ("topics", args.topics),
                                  ("exclude", args.exclude), ("max_bag_size", args.max_bag_size),
                                  ("max_bag_duration", args.max_bag_duration)) if v is not None}
    if recorder and args.record is None:
        raise InputError(f"--{next(iter(recorder)).replace('_', '-')} needs --record")
    if args.record is not None and args.record.suffix not in (".mcap", ""):
        raise InputError(f"--record {args.record} must be a .mcap file or a bag directory "
                         "(a path without a suffix)")
    if (args.max_bag_size or args.max_bag_duration) and args.record.suffix == ".mcap":
        raise InputError(f"--record {args.record}: splitting (--max-bag-size / "
                         "--max-bag-duration) needs a bag directory, not a .mcap file")
    town = resolve_town(args.town, args.net)  # one-line error for an unknown town / bad net
    policy = str(args.checkpoint) if args.checkpoint is not None else args.agent
    run_dir = args.run_dir or (cache_dir() / "stack" / time.strftime("run-%Y%m%d-%H%M%S"))
    log(f"gp3 stack: {town.name}, {args.routes} routes, policy {policy}, {args.mode}; "
        f"logs in {run_dir}")

    def on_route(r: dict) -> None:
        log(f"route {r.get('end_reason', '')}: completion {r.get('completion', 0):.2f}")

    result = run_stack(run_dir, policy=policy, town=town.name if args.net is None else None,
                       net=str(town.net_path) if args.net is not None else None,
                       density=args.density, seed=args.seed, routes=args.routes,
                       max_steps=args.max_steps, mode=args.mode, record=args.record,
                       nodes_config=args.nodes_config, on_route=on_route,
                       compose=args.compose, lag_steps=args.lag_steps,
                       overrides={"recorder_node": recorder} if recorder else None)
    records = [RouteRecord.from_dict(r) for r in result.records]
    if result.bridge_exit not in (0, None) and not result.interrupted:
        bridge_log = run_dir / ("gp3_container.log" if args.compose else "sim_bridge_node.log")
        last = tail(bridge_log, 1).strip() or "(no log)"
        result.lost.insert(0, f"sim_bridge_node stopped with exit code {result.bridge_exit} "
                              f"after {len(records)} of {args.routes} routes: {last} (logs in "
                              f"{run_dir})")
    agg = aggregate(records) if records else {}
    if records:
        log(format_table(records, agg))
    if args.record is not None:
        gap = any("recording" in x for x in result.lost)
        log(f"recording: {args.record}" + (" (INCOMPLETE: a span is missing)" if gap else ""))
    for what in result.lost:
        log(f"gp3 stack: lost: {what}")
    if args.json:
        emit_json({"town": town.name, "agent": policy, "density": args.density,
                   "seed": args.seed, "mode": args.mode, "compose": bool(args.compose),
                   "routes": [route_metrics(r) for r in records], "aggregate": agg,
                   "steps": result.steps, "commands": result.commands,
                   "deadline_misses": result.deadline_misses,
                   "record": str(args.record) if args.record is not None else None,
                   "run_dir": str(run_dir), "node_events": result.node_events,
                   "lost": result.lost})
    if result.interrupted:
        raise KeyboardInterrupt
    return 1 if result.lost else 0
