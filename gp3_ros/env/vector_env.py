"""Vectorised driving: one spawned worker process per environment, each with its own libsumo.

libsumo runs one simulation per process, so parallel worlds need processes; ``spawn`` (not
``fork``) because a forked child would inherit the parent's libsumo state. This is gymnasium's
``AsyncVectorEnv(context="spawn")`` (batched step/reset, observations through shared memory,
autoreset: the ``NEXT_STEP`` mode of gymnasium 1.x, i.e. the step after a terminal step resets that worker and
returns its first observation) with workers built by :func:`_make_worker_env`, which imports
libsumo in the child only, pins torch to one thread and starts a watchdog that ends the worker
when its parent process dies (besides gymnasium's own exit on a closed pipe, which a worker only
sees when it next waits for a command).

Towns are dealt round-robin to the workers (``towns=["town01", "town02"]`` with 4 workers gives
01, 02, 01, 02), as the paper trains on several towns at once. Worker ``i`` starts from seed
``seed + i * SEED_STRIDE`` and advances by one per episode, so no two workers share an episode.
The world state is not sent across the pipe (``state_in_info=False``): observations, rewards and
small info entries only.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from functools import partial
from typing import Any, Sequence

from gymnasium.vector import AsyncVectorEnv, AutoresetMode

from gp3_ros.core.errors import InputError
from gp3_ros.env.driving_env import DrivingEnv
from gp3_ros.world.towns import DEFAULT_TOWN, Town, resolve_town

SEED_STRIDE = 100_003


def _watch_parent(parent_pid: int, period_s: float = 1.0) -> None:
    while True:
        time.sleep(period_s)
        if os.getppid() != parent_pid:
            os._exit(0)


def _make_worker_env(town: Any, density: str, seed: int, config: Any, ego_driver: str,
                     observation_builder: Any, parent_pid: int, rules_config: Any = None,
                     prediction: str = "cv", expert: str | None = None,
                     bev_layout: str = "chw"):
    """Runs in the worker process: build the DrivingEnv there (libsumo imported here).

    gymnasium also calls it once in the parent for the spaces (no SUMO is started by that)."""
    if os.getpid() != parent_pid:
        threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()
        # Ctrl-C reaches the whole process group: the parent decides (it saves, then closes
        # the workers); a worker killed by it mid-step left the parent waiting on its pipe
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import torch

        torch.set_num_threads(1)
    except Exception:  # torch is optional for the world itself
        pass

    return DrivingEnv(town=town, density=density, seed=seed, config=config, ego_driver=ego_driver,
                      observation_builder=observation_builder, rules_config=rules_config,
                      state_in_info=False, prediction=prediction, expert=expert,
                      bev_layout=bev_layout)


def make_vector_env(towns: Sequence[Any] | str | None = None, n_envs: int = 2,
                    density: str = "regular", seed: int = 0, config: Any = None,
                    ego_driver: str = "policy", observation_builder: Any = None,
                    rules_config: Any = None, context: str = "spawn", prediction: str = "cv",
                    expert: str | None = None, autoreset_mode: str = "NextStep",
                    bev_layout: str = "chw"):
    """An ``AsyncVectorEnv`` of ``n_envs`` DrivingEnvs over ``towns`` (see module doc).

    ``observation_builder``: None (measurements only) or ``"default"`` (each worker makes the
    GP3Net observation builder for its town, with O_f from ``prediction``: ``"cv"``, ``"graph"``
    (the learned predictor runs in each worker) or ``"none"``). ``config``: a WorldConfig or a
    YAML path. ``expert="follower"``: each step's info carries the expert's action.
    ``autoreset_mode``: gymnasium's ``"NextStep"`` (default) or ``"SameStep"`` (the trainer's:
    the final observation comes in ``info["final_obs"]`` and the reset one is returned).
    ``bev_layout="hwc"``: each worker converts its BEV to the policy network's layout before
    sending it (the trainer's; :mod:`gp3_ros.policy.layout`).
    """
    if n_envs < 1:
        raise InputError(f"n_envs = {n_envs} must be >= 1")
    if towns is None:
        towns = [DEFAULT_TOWN]
    if isinstance(towns, str):
        towns = [towns]
    towns = list(towns)
    if not towns:
        raise InputError("towns is empty")
    if observation_builder is not None and not isinstance(observation_builder, str):
        raise InputError("observation_builder for a vector env must be None or 'default' "
                         "(builders are made in the workers)")
    # Resolve towns here so that a bad name fails in the parent with a clear message.

    resolved = [t if isinstance(t, Town) else resolve_town(t, None) for t in towns]
    pid = os.getpid()
    fns = [partial(_make_worker_env, resolved[i % len(resolved)], density,
                   seed + i * SEED_STRIDE, config, ego_driver, observation_builder, pid,
                   rules_config, prediction, expert, bev_layout) for i in range(n_envs)]

    # Observations through shared memory, the rest (rewards, infos, a final observation) through
    # the pipes: pickling a 774 KB BEV through a pipe cost 10.9 ms a worker step against 4.2 in
    # shared memory (4 workers, a trivial env, the 2 cores loaded; 0.6 ms on a quiet machine),
    # and gymnasium copies each batch out (copy=True), so a returned batch is never overwritten.
    return AsyncVectorEnv(fns, context=context, shared_memory=True, daemon=True,
                          autoreset_mode=AutoresetMode(autoreset_mode))
