"""Route jobs on Ray actors (``gp3 evaluate --backend ray [--ray-address ADDR]``).

Each actor is one process with one ``runner._Worker`` (its worlds and policies cached, one torch
thread), the same object a local worker process holds, so a job is driven exactly as by the local
backend and gives the same result. An actor returns the route result and the driver writes it
into the results folder (``runner.write_route_result``): the folder is the driver's, and the nodes
of a cluster need not share a file system (they need gp3_ros, SUMO, the models and any ``--net`` /
``--routes-file`` at the same paths). Ray is joined or started by the one set-up that ``gp3 train
--backend ray`` uses (``training.ray_backend.connect_ray``); without an address a local instance
with ``workers`` CPUs (default: this machine's) is started and stopped here.

One job per actor at a time, the next one sent as soon as an actor is free. An actor that dies
(libsumo can segfault, a node can leave) fails only the job it drove and is replaced; Ctrl-C or a
user error kills every actor (what finished is on disk).
"""

from __future__ import annotations

import collections
import functools
import os
from typing import Callable

from gp3_ros.evaluation.runner import (RunSettings, _run_in_worker, _Worker, one_torch_thread,
                                       write_route_result)
from gp3_ros.evaluation.suites import Job
from gp3_ros.training.ray_backend import connect_ray


class RouteActor:
    """The body of a Ray actor: one evaluation worker (``runner._Worker``)."""

    def __init__(self, settings: RunSettings) -> None:
        one_torch_thread()
        self.worker = _Worker(settings)

    def drive(self, job: Job) -> tuple[str, Job, object]:
        """(status, job, result or message), the route result not written (the driver does)."""
        return _run_in_worker(job, self.worker, write=False)

    def close(self) -> None:
        self.worker.close()


def run_on_ray(todo: list[Job], settings: RunSettings, workers: int | None,
               handle: Callable[[str, Job, object], None], address: str | None = None) -> None:
    """Drive ``todo`` on ``workers`` actors (None: one per CPU of the cluster) and pass every
    outcome to ``handle(status, job, payload)`` in the driver, which writes the finished ones."""
    import ray  # deferred: Ray is an optional backend and slow to import

    owns = connect_ray(address, max(1, workers or os.cpu_count() or 1))  # a local instance
    alive: list = []  # every actor started and not yet killed
    try:
        n = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_restarts=0)(RouteActor)
        shared = ray.put(settings)

        def start():
            alive.append(remote.remote(shared))
            return alive[-1]

        queue = collections.deque(todo)
        pending: dict = {}  # object ref -> (actor, job)
        idle = [start() for _ in range(min(n, len(todo)))]
        while queue or pending:
            while idle and queue:
                actor, job = idle.pop(), queue.popleft()
                pending[actor.drive.remote(job)] = (actor, job)
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                actor, job = pending.pop(ref)
                try:
                    status, job, payload = ray.get(ref)
                except ray.exceptions.RayError as e:  # the actor's process or node died
                    alive.remove(actor)
                    ray.kill(actor)
                    idle.append(start())
                    handle("error", job, f"the Ray worker died ({type(e).__name__})")
                    continue
                idle.append(actor)
                if status == "ok":
                    write_route_result(settings, job, payload)
                handle(status, job, payload)
        try:
            ray.get([a.close.remote() for a in alive], timeout=30)
        except Exception:  # noqa: BLE001 - an actor that died has nothing left to close
            pass
    finally:
        for a in alive:
            try:
                ray.kill(a)
            except Exception:  # noqa: BLE001 - already gone
                pass
        if owns:
            ray.shutdown()


def ray_executor(address: str | None = None) -> Callable:
    """The ``execute`` argument of ``runner.run_jobs`` that drives the jobs on Ray."""
    return functools.partial(run_on_ray, address=address)
