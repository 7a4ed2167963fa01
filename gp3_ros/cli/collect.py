"""``gp3 collect``: the autopilot roams the towns and records every agent in sensor range.

The paper's data collection for the predictor: SUMO's autopilot drives the ego (missions chain
on arrival), and the world's :class:`~gp3_ros.world.trajectory_log.TrajectoryLog` records the
vehicles and pedestrians within ``sensor_range_m`` every 0.4 s. One *unit* = (town, density,
seed), ``--steps`` world steps (0.1 s) long, written to ``OUT/<part>/<town>_<density>_s<seed>_*``.

Splits (by town and seed): ``test`` = the ``--test-towns`` (held-out towns, default town02,
NoCrash's "new town"); among the other towns, ``val`` = the ``--val-seeds`` (default: the last
seed given), ``train`` = the rest. ``--net PATH ...`` records on a user's SUMO networks instead of
the towns; they are held out (the ``test`` split) unless ``--test-towns`` names others (a user
network's town name is its file stem plus the start of its hash, as ``gp3 towns --net`` prints). Resumable: a finished unit leaves ``<unit>.done`` and is
skipped; an interrupted one keeps what it had flushed (episodes are flushed every ``max_frames``
samples and on Ctrl-C) and is redone from scratch on the next run (its partial directories are
replaced, so nothing is counted twice). The format is in docs/predictor.md.
"""

from __future__ import annotations

import dataclasses
import itertools
import shutil
from pathlib import Path

from gp3_ros.agents.autopilot import AutopilotAgent
from gp3_ros.cli.common import (add_json_flag, add_quiet_flag, emit_json, log, positive_int,
                                progress, seed_int, set_quiet)
from gp3_ros.core.episodes import run_episodes
from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_json_atomic


def register(sub) -> None:
    p = sub.add_parser("collect", help="record agent trajectories for the predictor",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument("--towns", nargs="+", default=None,
                   help="towns (default: every town); the --test-towns among them form test/")
    p.add_argument("--net", nargs="+", default=None, metavar="PATH",
                   help="record on these SUMO .net.xml[.gz] instead of the towns (held out: "
                        "the test split unless --test-towns says otherwise)")
    p.add_argument("--densities", nargs="+", default=["regular", "dense"],
                   help="background densities (default regular dense)")
    p.add_argument("--seeds", nargs="+", type=seed_int, default=[0, 1, 2],
                   help="seeds per town and density (default 0 1 2)")
    p.add_argument("--steps", type=positive_int, default=3000,
                   help="world steps of 0.1 s per (town, density, seed) (default 3000 = 300 s)")
    p.add_argument("--test-towns", nargs="+", default=None,
                   help="held-out towns: the test split (default town02; with --net: the nets)")
    p.add_argument("--val-seeds", nargs="+", type=seed_int, default=None,
                   help="seeds of the validation split (default: the last of --seeds)")
    p.add_argument("--config", type=Path, default=None, help="world.yaml overrides")
    p.add_argument("--max-frames", type=positive_int, default=250,
                   help="flush an episode directory every this many 0.4 s samples (default 250)")
    add_json_flag(p)
    add_quiet_flag(p)
    p.set_defaults(func=run)


def split_of(town: str, seed: int, test_towns: list[str], val_seeds: list[int]) -> str:
    if town in test_towns:
        return "test"
    return "val" if seed in val_seeds else "train"


def unit_name(town: str, density: str, seed: int) -> str:
    return f"{town}_{density}_s{seed}"


def _clear_partial(part_dir: Path, name: str) -> None:
    for d in part_dir.glob(f"{name}_*"):
        if d.is_dir():
            shutil.rmtree(d)
    for d in part_dir.glob(f".{name}_*"):
        if d.is_dir():
            shutil.rmtree(d, ignore_errors=True)


def collect_unit(out: Path, part: str, town, density: str, seed: int, steps: int, cfg,
                 max_frames: int, bar_update=None) -> dict:
    """Drive one unit and write its episodes; returns counts. Ctrl-C flushes and re-raises."""
    # deferred: `gp3 --help` imports this module (see gp3_ros/cli/main.py)
    from gp3_ros.world.trajectory_log import TrajectoryLog
    from gp3_ros.world.world import DrivingWorld

    part_dir = out / part
    part_dir.mkdir(parents=True, exist_ok=True)
    name = unit_name(town.name, density, seed)
    _clear_partial(part_dir, name)
    cfg = dataclasses.replace(cfg, max_episode_steps=max(steps, 1))
    agent = AutopilotAgent(seed)
    world = DrivingWorld(cfg, town, density, seed, ego_driver=agent.ego_driver)
    tlog = TrajectoryLog(part_dir, town.name, density, cfg.sensor_range_m, cfg.log_stride,
                         cfg.step_length, max_frames=max_frames, prefix=f"{name}_ep")
    done, episode = 0, 0
    try:  # episode k of the unit: seed seed * 1000 + k
        for ev in run_episodes(world, agent, (seed * 1000 + k for k in itertools.count())):
            if ev.is_reset:
                tlog.begin_episode(ev.seed, ev.episode)
                tlog.record(ev.state, world.ego_id)
                continue
            tlog.record(ev.state, world.ego_id)
            done += 1
            if bar_update and done % 100 == 0:
                bar_update(100)
            if ev.done or done >= steps:
                tlog.end_episode()
                episode += 1
                if done >= steps:
                    break
    finally:
        tlog.close()
        world.close()
    write_json_atomic(part_dir / f"{name}.done",
                      {"town": town.name, "density": density, "seed": seed, "steps": steps,
                       "episodes": episode, "dirs": [p.name for p in tlog.written]},
                      indent=None, sort_keys=False)
    return {"unit": name, "part": part, "episodes": episode, "dirs": len(tlog.written)}


def run(args) -> int:
    set_quiet(args.quiet)
    # deferred: the world modules load numpy and SUMO's tools, which `gp3 --help` must not wait
    # for (it imports every subcommand module)
    from gp3_ros.world.demand import density_names
    from gp3_ros.world.towns import TOWN_NAMES, get_town, town_from_net
    from gp3_ros.world.world import load_world_config

    nets = getattr(args, "net", None)
    if nets is not None and args.towns is not None:
        raise InputError("--net and --towns exclude each other; give one")
    if nets is not None:
        by_name = {}
        for path in nets:
            town = town_from_net(path)
            by_name[town.name] = town
        towns = list(by_name)
        test_towns = list(args.test_towns) if args.test_towns is not None else towns
    else:
        towns = args.towns or list(TOWN_NAMES)
        test_towns = list(args.test_towns) if args.test_towns is not None else ["town02"]
        for t in towns + test_towns:
            if t not in TOWN_NAMES:
                raise InputError(f"--towns: unknown town {t!r} (known: {', '.join(TOWN_NAMES)})")
        by_name = {}
    for d in args.densities:
        if d not in density_names():
            raise InputError(f"--densities: unknown density {d!r} "
                             f"(known: {', '.join(density_names())})")
    if args.steps < 1:
        raise InputError(f"--steps = {args.steps} must be >= 1")
    if args.max_frames < 1:
        raise InputError(f"--max-frames = {args.max_frames} must be >= 1")
    val_seeds = args.val_seeds if args.val_seeds is not None else args.seeds[-1:]
    cfg = load_world_config(args.config)
    args.out.mkdir(parents=True, exist_ok=True)
    units = [(t, d, s) for t in towns for d in args.densities for s in args.seeds]
    todo = []
    for t, d, s in units:
        part = split_of(t, s, test_towns, val_seeds)
        if not (args.out / part / f"{unit_name(t, d, s)}.done").is_file():
            todo.append((part, t, d, s))
    log(f"{len(units)} units, {len(units) - len(todo)} already done, {len(todo)} to collect")
    manifest = {"towns": towns, "densities": args.densities, "seeds": args.seeds,
                "nets": {n: str(t.net_path) for n, t in by_name.items()},
                "test_towns": test_towns, "val_seeds": val_seeds,
                "steps": args.steps, "format": "gp3_ros trajectory log v1 (docs/predictor.md)"}
    write_json_atomic(args.out / "collect.json", manifest, indent=2, sort_keys=False)
    results = []
    bar = progress(range(len(todo) * args.steps), desc="collect", total=len(todo) * args.steps)
    upd = getattr(bar, "update", None)
    try:
        for part, t, d, s in todo:
            town = by_name[t] if t in by_name else get_town(t)
            results.append(collect_unit(args.out, part, town, d, s, args.steps, cfg,
                                        args.max_frames, upd))
    finally:
        if hasattr(bar, "close"):
            bar.close()
    log(f"collected {len(results)} units into {args.out}")
    if args.json:
        emit_json({"out": str(args.out), "collected": results,
                   "skipped": len(units) - len(todo)})
    return 0
