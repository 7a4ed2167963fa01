"""``gp3 bench observation``: env steps per second with the full observation, on one core.

World step (SUMO + our rules) plus the full 21-channel observation with constant-velocity
predictions, at ``regular`` density in the default town, the static map rasterised once before
the clock starts (its one-off cost is reported as ``static_map_ms``). Episode resets are not timed
(they are SUMO restarts, not steps). ``steps_per_s`` / ``ms_per_step`` are wall clock;
``cpu_ms_per_step`` is this process's CPU time (SUMO runs in-process via libsumo), which a busy
shared machine inflates less. Per-part means in ms per step: ``world_ms``, ``update_ms``
(ring buffer + track histories), ``context_crop_ms`` (one warpAffine + LUT unpacking),
``dynamic_layers_ms`` (route, past boxes, stop lines), ``prediction_ms``, ``future_masks_ms``.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

from gp3_ros.agents.autopilot import make_agent
from gp3_ros.benchmarks.report import add_report_args, finish
from gp3_ros.cli.common import add_seed, log, non_negative_int, positive_int, progress
from gp3_ros.core.episodes import run_episodes
from gp3_ros.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("observation", help="env steps/s with the full GP3Net observation",
                       description="World step + full observation (all channels, constant-"
                                   "velocity predictions) on one core; per-part breakdown.")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--town", default=None, help="town (default: the default town)")
    g.add_argument("--net", default=None, help="a SUMO .net.xml instead of a town")
    p.add_argument("--density", default="regular", help="traffic density (default regular)")
    p.add_argument("--steps", type=positive_int, default=3000, help="timed steps (default 3000)")
    p.add_argument("--warmup", type=non_negative_int, default=100, help="untimed steps first (default 100)")
    p.add_argument("--agent", default="autopilot", choices=["autopilot", "random"],
                   help="ego driver (default autopilot: long episodes, few resets)")
    p.add_argument("--config", type=Path, default=None, help="observation config YAML")
    add_seed(p)
    add_report_args(p)
    p.set_defaults(func=run)


def run(args) -> int:
    if args.steps < 1 or args.warmup < 0:
        raise InputError(f"--steps = {args.steps} must be >= 1 and --warmup >= 0")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a pinned dependency
        pass
    import cv2  # deferred, as torch: `gp3 --help` must not wait for them

    cv2.setNumThreads(1)
    from gp3_ros.observation.builder import ObservationBuilder, load_observation_config
    from gp3_ros.observation.static_map import StaticMap
    from gp3_ros.world.towns import resolve_town
    from gp3_ros.world.world import DrivingWorld

    cfg = load_observation_config(args.config)
    town = resolve_town(args.town, args.net)
    t0 = time.perf_counter()
    smap = StaticMap.from_net(town.net_path, cfg.static_map, px_per_m=cfg.bev.px_per_m)
    static_ms = (time.perf_counter() - t0) * 1e3
    builder = ObservationBuilder(cfg, smap)
    agent = make_agent(args.agent, args.seed)
    world = DrivingWorld(None, town, args.density, args.seed, ego_driver=agent.ego_driver)
    parts = ("context_crop", "dynamic_layers", "prediction", "future_masks")
    world_s = update_s = 0.0
    resets = 0
    n_veh = n_ped = 0
    try:  # episode k: seed args.seed + k
        events = run_episodes(world, agent, itertools.count(args.seed))
        builder.reset()
        builder.update(next(events).state)
        total = args.warmup + args.steps
        for i in progress(range(total), "bench observation"):
            if i == args.warmup:
                builder.timings = {}
                world_s = update_s = 0.0
                t_start = time.perf_counter()
                c_start = time.process_time()
            ev = next(events)  # the agent's action and the world step
            t2 = time.perf_counter()
            state = ev.state
            builder.update(state)
            t3 = time.perf_counter()
            obs = builder.build()
            world_s += ev.seconds  # world.step alone
            update_s += t3 - t2
            if i >= args.warmup:
                n_veh += len(state.vehicles)
                n_ped += len(state.pedestrians)
            if ev.done:  # a reset is a SUMO restart: not a step, not timed
                t_r, c_r = time.perf_counter(), time.process_time()
                resets += 1
                builder.reset()
                builder.update(next(events).state)
                if i >= args.warmup:
                    t_start += time.perf_counter() - t_r
                    c_start += time.process_time() - c_r
        elapsed = time.perf_counter() - t_start
        cpu = time.process_time() - c_start
    finally:
        world.close()
    n = args.steps
    ms = {f"{p}_ms": builder.timings.get(p, 0.0) / n * 1e3 for p in parts}
    figures = {
        "town": town.name, "density": args.density, "agent": args.agent, "steps": n,
        "channels": len(obs.channels), "bev_shape": list(obs.bev.shape),
        "steps_per_s": n / elapsed, "ms_per_step": elapsed / n * 1e3,
        "cpu_ms_per_step": cpu / n * 1e3,  # process CPU time: less sensitive to a busy machine
        "world_ms": world_s / n * 1e3, "update_ms": update_s / n * 1e3, **ms,
        "observation_ms": update_s / n * 1e3 + sum(ms.values()),
        "static_map_ms": static_ms, "static_map_tiles": smap.n_tiles,
        "static_map_kib": smap.compressed_bytes / 1024,
        "mean_vehicles_in_state": n_veh / n, "mean_pedestrians_in_state": n_ped / n,
        "resets": resets, "target_steps_per_s": 500,
    }
    lines = [f"{town.name} {args.density}: {figures['steps_per_s']:.0f} env steps/s "
             f"({figures['ms_per_step']:.3f} ms/step; world {figures['world_ms']:.3f} ms, "
             f"observation {figures['observation_ms']:.3f} ms)",
             f"  cpu_ms_per_step: {figures['cpu_ms_per_step']:.3f} (process CPU time)"]
    lines += [f"  {k}: {v:.3f}" for k, v in figures.items() if k.endswith("_ms")]
    log(f"static map: {smap.n_tiles} tiles, {figures['static_map_kib']:.0f} KiB compressed")
    return finish(args, "observation", figures, lines)
