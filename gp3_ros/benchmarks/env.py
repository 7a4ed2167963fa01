"""``gp3 bench env``: world steps per second on one core, beside highway-env's ``highway-v0``.

Our side: one DrivingWorld (``--town``, ``--density regular`` by default) with the ego driven by
uniform random actions; everything a step does except the observation tensor (bicycle model,
moveToXY, SUMO step, context-subscription read, route projection, v_assigned, infractions,
reward, bookkeeping). ``steps_per_s`` counts step() time only; resets (SUMO load + warm-up + spawn,
frequent with random actions) are reported apart as ``reset_ms`` and in ``wall_steps_per_s``.

Reference: highway-env ``highway-v0`` at the same 10 Hz (``simulation_frequency`` =
``policy_frequency`` = 10) with ``vehicles_count`` 50, random actions, measured in the same run
the same way (step time only). The process is pinned to one CPU so both get one core.
"""

from __future__ import annotations

import itertools
import os
import time

from gp3_ros.agents.autopilot import RandomAgent
from gp3_ros.benchmarks.report import add_report_args, finish
from gp3_ros.cli.common import non_negative_int, positive_int, progress, seed_int
from gp3_ros.core.episodes import run_episodes
from gp3_ros.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("env", help="world steps/s (random ego) beside highway-env highway-v0",
                       description=__doc__)
    p.add_argument("--town", default=None, help="town (default town01)")
    p.add_argument("--net", default=None, help="or a SUMO .net.xml")
    p.add_argument("--density", default="regular", help="background density (default regular)")
    p.add_argument("--steps", type=positive_int, default=5000, help="world steps to time (default 5000)")
    p.add_argument("--highway-steps", type=non_negative_int, default=300,
                   help="highway-env steps to time (default 300; 0 skips it)")
    p.add_argument("--seed", type=seed_int, default=0)
    add_report_args(p)
    p.set_defaults(func=run)


def _pin_one_core() -> int | None:
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return cpu
    except (AttributeError, OSError):
        return None


def bench_world(town, density: str, steps: int, seed: int) -> dict:
    # deferred: `gp3 --help` imports this module (see gp3_ros/cli/main.py)
    from gp3_ros.world.world import TIMER_KEYS, DrivingWorld

    world = DrivingWorld(None, town, density, seed)
    agent = RandomAgent(seed)
    events = run_episodes(world, agent, itertools.count(seed))  # episode k: seed + k
    resets, reset_s = 1, next(events).seconds  # world.reset / world.step time alone
    for k in TIMER_KEYS:
        world.timers[k] = 0.0
    step_s, n_veh, n_ped = 0.0, 0, 0
    wall0 = time.perf_counter()
    for i in progress(range(steps), desc="world steps", total=steps):
        ev = next(events)
        step_s += ev.seconds
        n_veh += len(ev.state.vehicles)
        n_ped += len(ev.state.pedestrians)
        if ev.done:
            reset_s += next(events).seconds
            resets += 1
    wall = time.perf_counter() - wall0
    ts = world.session.ts
    out = {"steps": steps, "steps_per_s": steps / step_s, "ms_per_step": 1e3 * step_s / steps,
           "wall_steps_per_s": steps / wall, "resets": resets,
           "reset_ms": 1e3 * reset_s / resets,
           "vehicles_in_network": int(ts.vehicle.getIDCount()),
           "persons_in_network": int(ts.person.getIDCount()),
           "vehicles_read_per_step": n_veh / steps, "pedestrians_read_per_step": n_ped / steps}
    for k in TIMER_KEYS:
        out[f"{k}_ms"] = 1e3 * world.timers[k] / steps
    world.close()
    return out


def bench_highway(steps: int, seed: int) -> dict:
    # gymnasium: loaded on first use, not when this module is imported
    import gymnasium as gym

    try:
        import highway_env  # noqa: F401  (registers the envs)
    except ImportError:
        return {"highway_env_error": "highway-env is not installed"}
    env = gym.make("highway-v0", config={"vehicles_count": 50, "simulation_frequency": 10,
                                         "policy_frequency": 10, "duration": 10_000})
    env.reset(seed=seed)
    env.action_space.seed(seed)
    step_s = 0.0
    for _ in progress(range(steps), desc="highway-v0 steps", total=steps):
        a = env.action_space.sample()
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        step_s += time.perf_counter() - t
        if term or trunc:
            env.reset()
    env.close()
    return {"highway_env_steps_per_s": steps / step_s, "highway_env_steps": steps,
            "highway_env_config": {"vehicles_count": 50, "simulation_frequency": 10,
                                   "policy_frequency": 10}}


def run(args) -> int:
    # deferred: `gp3 --help` imports this module (see gp3_ros/cli/main.py)
    from gp3_ros.world.towns import resolve_town

    if args.steps < 1 or args.highway_steps < 0:
        raise InputError(f"--steps {args.steps} must be >= 1 and --highway-steps "
                         f"{args.highway_steps} >= 0")
    town = resolve_town(args.town, args.net)
    cpu = _pin_one_core()
    figures = {"town": town.name, "density": args.density, "pinned_cpu": cpu}
    figures.update(bench_world(town, args.density, args.steps, args.seed))
    if args.highway_steps:
        figures.update(bench_highway(args.highway_steps, args.seed))
    lines = [f"world ({town.name}, {args.density}): {figures['steps_per_s']:.0f} steps/s "
             f"({figures['ms_per_step']:.3f} ms: " + ", ".join(
                 f"{k[:-3]} {figures[k]:.3f}" for k in figures if k.endswith("_ms")
                 and k != "reset_ms") + ")",
             f"reset {figures['reset_ms']:.1f} ms x {figures['resets']}"]
    if "highway_env_steps_per_s" in figures:
        lines.append(f"highway-env highway-v0 (10 Hz, 50 vehicles): "
                     f"{figures['highway_env_steps_per_s']:.1f} steps/s")
    return finish(args, "env", figures, lines)
