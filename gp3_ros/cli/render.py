"""``gp3 render``: drive the world a few steps and write a PNG of one GP3Net observation.

Every channel as a labelled tile plus a colour composite, so that a person can check the
observation at a glance (see docs/observation.md).
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from gp3_ros.agents.autopilot import make_agent
from gp3_ros.cli.common import (add_json_flag, add_quiet_flag, add_seed, emit_json, log,
                                non_negative_int, progress, set_quiet)
from gp3_ros.core.episodes import run_episodes
from gp3_ros.core.errors import InputError
from gp3_ros.prediction.routing import PREDICTOR_NAMES, resolve_predictor


def register(sub) -> None:
    p = sub.add_parser("render", help="write a PNG of one observation (tiles + composite)",
                       description="Drive the world N steps (autopilot by default) and write a "
                                   "PNG of the last observation: every channel as a labelled tile "
                                   "plus a colour composite.")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--town", default=None, help="town name (default: the default town)")
    g.add_argument("--net", default=None, help="a SUMO .net.xml instead of a town")
    p.add_argument("--density", default="regular", help="traffic density (default regular)")
    add_seed(p)
    p.add_argument("--steps", type=non_negative_int, default=80, help="world steps of 0.1 s before the "
                   "picture (default 80)")
    p.add_argument("--agent", default="autopilot", choices=["autopilot", "random"],
                   help="who drives the ego (default autopilot)")
    p.add_argument("--predictor", default="cv", choices=PREDICTOR_NAMES,
                   help="who predicts the future masks (default cv: constant velocity; graph = "
                        "the learned model with its shipped weights; none = no future masks; "
                        "constant_velocity = cv)")
    p.add_argument("--busiest", action="store_true",
                   help="picture the step with the most agents/lights/future mass in view "
                        "instead of the last one")
    p.add_argument("--config", type=Path, default=None,
                   help="observation config YAML (default config/observation.yaml)")
    p.add_argument("--out", type=Path, default=Path("observation.png"),
                   help="output PNG (default observation.png)")
    add_json_flag(p)
    add_quiet_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    set_quiet(args.quiet)
    if args.steps < 0:
        raise InputError(f"--steps = {args.steps} must be >= 0")
    if args.out.suffix.lower() != ".png":
        raise InputError(f"--out {str(args.out)!r} must end in .png")
    # deferred: numpy, OpenCV, gymnasium and SUMO's tools, which `gp3 --help` must not wait for
    from gp3_ros.observation.builder import ObservationBuilder, load_observation_config
    from gp3_ros.observation.render import save_observation
    from gp3_ros.observation.static_map import StaticMap
    from gp3_ros.world.towns import resolve_town
    from gp3_ros.world.world import DrivingWorld

    cfg = load_observation_config(args.config)
    town = resolve_town(args.town, args.net)
    agent = make_agent(args.agent, args.seed)
    smap = StaticMap.from_net(town.net_path, cfg.static_map, px_per_m=cfg.bev.px_per_m)
    builder = ObservationBuilder(cfg, smap, resolve_predictor(args.predictor))
    world = DrivingWorld(None, town, args.density, args.seed, ego_driver=agent.ego_driver)
    try:  # episode k: seed args.seed + k
        events = run_episodes(world, agent, itertools.count(args.seed))
        state = next(events).state
        builder.reset()
        builder.update(state)
        dyn = [i for i, n in enumerate(builder.channels)
               if n.endswith("_t0") or n.startswith("future")]
        best = (-1.0, None, state)
        for _ in progress(range(args.steps), "driving"):
            ev = next(events)
            if ev.done:  # the next episode starts at once; the picture is of its first state
                ev = next(events)
                builder.reset()
            state = ev.state
            builder.update(state)
            if args.busiest:
                o = builder.build()
                score = float(np.count_nonzero(o.bev[dyn]))
                if score > best[0]:
                    best = (score, o, state)
        obs = builder.build()
        if args.busiest and best[1] is not None:
            _, obs, state = best
    finally:
        world.close()
    title = (f"{town.name}, {args.density}, seed {args.seed}, t = {state.time:.1f} s\n"
             f"{len(state.vehicles)} vehicles, {len(state.pedestrians)} pedestrians near the ego")
    out = save_observation(builder, obs, args.out, title)
    log(f"wrote {out} ({len(obs.channels)} channels)")
    if args.json:
        emit_json({"out": str(out), "town": town.name, "channels": obs.channels,
                   "shape": list(obs.bev.shape), "measurements": obs.measurements,
                   "time": state.time})
    return 0
