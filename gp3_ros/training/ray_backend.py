"""Rollout workers as Ray actors (``gp3 train --backend ray [--ray-address ADDR]``).

Each actor owns one DrivingEnv (one SUMO: an actor is a process) and applies gymnasium's
``SameStep`` autoreset itself; :class:`RayVectorEnv` batches their results exactly as gymnasium's
vector envs do (it is a ``gymnasium.vector.VectorEnv`` and uses its info batching), so the
collector and the learner on the driver cannot tell it from the local backend. Without an
address, a local Ray instance is started (and stopped on close); with one, the actors run on that
existing cluster (every node needs gp3_ros and SUMO installed).
"""

from __future__ import annotations

import socket
from typing import Any, Sequence

import numpy as np
from gymnasium.vector import VectorEnv
from gymnasium.vector.utils import batch_space

from gp3_ros.core.errors import InputError
from gp3_ros.env.driving_env import DrivingEnv
from gp3_ros.env.vector_env import SEED_STRIDE
from gp3_ros.world.towns import Town, resolve_town


def connect_ray(address: str | None, num_cpus: int) -> bool:
    """Join the Ray cluster at ``address``, or start a local instance with ``num_cpus`` CPUs when
    it is None (the one Ray set-up of ``gp3 train`` and ``gp3 evaluate``). True when this call
    started or joined it (the caller shuts it down), False when Ray was already initialised.
    A missing package or an address that does not answer is a one-line InputError."""
    try:
        import ray
    except ImportError:
        raise InputError("--backend ray needs the ray package (pip install ray)") from None
    if ray.is_initialized():
        return False
    check_ray_address(address)
    try:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
    except (ConnectionError, ValueError, RuntimeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputError(f"--ray-address {address!r}: cannot connect ({msg[:160]})") from None
    return True


def check_ray_address(address: str | None) -> None:
    """A ``host:port`` (or ``ray://host:port``) that does not accept a TCP connection within 5 s
    is a one-line InputError: ``ray.init`` itself retries such an address for minutes."""
    if not address or address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rsplit("/", 1)[0]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--ray-address {address!r}: expected host:port, ray://host:port or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=5).close()
    except OSError as e:
        raise InputError(f"--ray-address {address!r}: cannot connect ({e.strerror or e})"
                         ) from None


class _EnvWorker:
    """The body of a Ray actor: a DrivingEnv with SameStep autoreset."""

    def __init__(self, town: Any, density: str, seed: int, config: Any, prediction: str,
                 expert: str | None) -> None:
        # torch: loaded on first use, not when this module is imported
        import torch

        torch.set_num_threads(1)

        self.env = DrivingEnv(town=town, density=density, seed=seed, config=config,
                              observation_builder="default", state_in_info=False,
                              prediction=prediction, expert=expert,
                              bev_layout="hwc")  # the trainer's (gp3_ros.policy.layout)

    def spaces(self):
        return self.env.observation_space, self.env.action_space

    def reset(self, seed: int | None):
        return self.env.reset(seed=seed)

    def step(self, action):
        obs, reward, term, trunc, info = self.env.step(action)
        if term or trunc:
            reset_obs, reset_info = self.env.reset()
            info = {"final_info": info, "final_obs": obs, **reset_info}
            obs = reset_obs
        return obs, reward, term, trunc, info

    def close(self) -> None:
        self.env.close()


class RayVectorEnv(VectorEnv):
    def __init__(self, towns: Sequence[Any], n_envs: int, density: str, seed: int, config: Any,
                 prediction: str = "cv", expert: str | None = None,
                 address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise InputError("--backend ray needs the ray package (pip install ray)") from None

        self._ray = ray
        self._owns_ray = connect_ray(address, max(2, n_envs))
        towns = [t if isinstance(t, Town) else resolve_town(t, None) for t in towns]
        actor = ray.remote(num_cpus=1)(_EnvWorker)
        self.actors = [actor.remote(towns[i % len(towns)], density, seed + i * SEED_STRIDE,
                                    config, prediction, expert) for i in range(n_envs)]
        self.num_envs = int(n_envs)
        obs_space, act_space = ray.get(self.actors[0].spaces.remote())
        self.single_observation_space = obs_space
        self.single_action_space = act_space

        self.observation_space = batch_space(obs_space, self.num_envs)
        self.action_space = batch_space(act_space, self.num_envs)

    @staticmethod
    def _stack(obs: list[dict]) -> dict[str, np.ndarray]:
        return {k: np.stack([o[k] for o in obs]) for k in obs[0]}

    def reset(self, *, seed=None, options=None):
        seeds = seed if isinstance(seed, (list, tuple)) else [seed] * self.num_envs
        results = self._ray.get([a.reset.remote(s) for a, s in zip(self.actors, seeds)])
        infos: dict = {}
        for i, (_, info) in enumerate(results):
            infos = self._add_info(infos, info, i)
        return self._stack([o for o, _ in results]), infos

    def step(self, actions):
        actions = np.asarray(actions)
        results = self._ray.get([a.step.remote(actions[i]) for i, a in enumerate(self.actors)])
        infos: dict = {}
        for i, r in enumerate(results):
            infos = self._add_info(infos, r[4], i)
        return (self._stack([r[0] for r in results]),
                np.array([r[1] for r in results], np.float64),
                np.array([r[2] for r in results], bool), np.array([r[3] for r in results], bool),
                infos)

    def close(self, **kwargs) -> None:
        try:
            self._ray.get([a.close.remote() for a in self.actors], timeout=30)
        except Exception:  # noqa: BLE001 - an actor that died has nothing left to close
            pass
        for a in self.actors:
            self._ray.kill(a)
        if self._owns_ray:
            self._ray.shutdown()
