"""``gp3 bench stack``: command latency and resources of the node stack, all nodes as processes.

Runs ``gp3 stack`` in lockstep for ``--steps`` steps, the recorder included (every topic to
``bench.mcap`` in the run folder; ``--no-record`` leaves it out), and reports
the latency from the bridge publishing step t to it receiving the command for step t
(``p50_ms``, ``p99_ms``, ``mean_ms``, ``max_ms``; the first ``--warmup`` steps, which include the
nodes' first-call set-up, are left out), wall-clock ``steps_per_s`` (lockstep: the whole loop of
world step + prediction + O_f + policy), and per node the CPU share (CPU seconds / wall seconds
of its life, 1.0 = one core) and the peak resident memory, summed in ``rss_mb_total``. Targets:
p99 under 25 ms (a quarter of the 100 ms control period) and under 2 GB resident in all.
"""

from __future__ import annotations

import time
from pathlib import Path

from gp3_ros.benchmarks.report import add_report_args, finish
from gp3_ros.cli.common import add_seed, log, non_negative_int, positive_int

P99_TARGET_MS = 25.0
RSS_TARGET_MB = 2048.0


def register(sub) -> None:
    from gp3_ros.agents import POLICY_AGENTS

    p = sub.add_parser("stack", help="latency and memory of the ROS 2 node stack",
                       description=__doc__)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--town", default=None, help="town (default: the default town)")
    g.add_argument("--net", default=None, help="a SUMO .net.xml instead of a town")
    p.add_argument("--density", default="regular", choices=["empty", "regular", "dense"],
                   help="traffic density (default regular)")
    p.add_argument("--steps", type=positive_int, default=300,
                   help="lockstep steps to drive (default 300)")
    p.add_argument("--warmup", type=non_negative_int, default=10,
                   help="first steps left out of the latency figures (default 10)")
    p.add_argument("--agent", default="gp3", choices=list(POLICY_AGENTS),
                   help="shipped policy (default gp3)")
    p.add_argument("--checkpoint", type=Path, default=None, help="a policy checkpoint instead")
    p.add_argument("--record", type=Path, default=None,
                   help="record to this file (default: bench.mcap in the run folder)")
    p.add_argument("--no-record", action="store_true", help="run without the recorder node")
    add_seed(p)
    add_report_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import numpy as np

    from gp3_ros.core.errors import InputError
    from gp3_ros.core.paths import cache_dir
    from gp3_ros.nodes.launcher import run_stack, tail
    from gp3_ros.world.towns import resolve_town

    town = resolve_town(args.town, args.net)
    policy = str(args.checkpoint) if args.checkpoint is not None else args.agent
    run_dir = cache_dir() / "stack" / time.strftime("bench-%Y%m%d-%H%M%S")
    log(f"bench stack: {town.name}, {args.steps} steps, policy {policy}; logs in {run_dir}")
    t0 = time.monotonic()
    result = run_stack(run_dir, policy=policy, town=town.name if args.net is None else None,
                       net=str(town.net_path) if args.net is not None else None,
                       density=args.density, seed=args.seed, max_steps=args.steps,
                       record=None if args.no_record else (args.record or run_dir / "bench.mcap"))
    wall = time.monotonic() - t0
    if result.bridge_exit != 0 or result.interrupted:
        raise InputError(f"the stack stopped early (bridge exit {result.bridge_exit}): "
                         f"{tail(run_dir / 'sim_bridge_node.log', 1).strip()}")
    lat = np.asarray(result.latency_ms[args.warmup:], float)
    if lat.size == 0:
        raise InputError(f"--steps {args.steps} leaves no step after --warmup {args.warmup}")
    nodes = {name: {"cpu_share": u["cpu_share"], "rss_mb": u["rss_mb"]}
             for name, u in result.usage.items()}
    rss_total = float(sum(u["rss_mb"] for u in nodes.values()))
    driving_s = float(np.sum(result.latency_ms)) / 1e3
    figures = {"town": town.name, "policy": policy, "density": args.density,
               "recorder": not args.no_record,
               "steps": result.steps, "warmup_steps": args.warmup,
               "p50_ms": float(np.percentile(lat, 50)), "p99_ms": float(np.percentile(lat, 99)),
               "mean_ms": float(lat.mean()), "max_ms": float(lat.max()),
               "steps_per_s": result.steps / max(driving_s, 1e-9),
               "wall_s_incl_startup": wall, "nodes": nodes, "rss_mb_total": rss_total,
               "p99_target_ms": P99_TARGET_MS, "p99_target_met": bool(
                   np.percentile(lat, 99) < P99_TARGET_MS),
               "rss_target_mb": RSS_TARGET_MB, "rss_target_met": rss_total < RSS_TARGET_MB}
    lines = [f"latency bridge -> command: p50 {figures['p50_ms']:.1f} ms, p99 "
             f"{figures['p99_ms']:.1f} ms (target {P99_TARGET_MS:g}), "
             f"{figures['steps_per_s']:.1f} steps/s",
             f"resident memory {rss_total:.0f} MB in all (target {RSS_TARGET_MB:g})"]
    lines += [f"  {n}: cpu {u['cpu_share']:.2f}, {u['rss_mb']:.0f} MB" for n, u in nodes.items()]
    return finish(args, "stack", figures, lines)
