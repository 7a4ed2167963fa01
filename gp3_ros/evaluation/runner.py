"""Drive route jobs, resumably and in parallel, into a results folder.

Layout of a results folder (``gp3 evaluate --out DIR``)::

    DIR/routes/<agent>/<town>/<density>/<condition>/seed<episode seed>.json   one per finished route
    DIR/summary.json                                                          the suite's figures

Each route file is written atomically by the worker that drove it (``core.files.write_atomic``)
the moment the route ends, so a killed evaluation loses at most the routes in flight, and a
restarted one skips every job whose file exists with the same configuration hash (world, rules,
condition, package version and the content of the user's route files; for a learned agent also
the content hash of its model file; a file from another configuration or model is driven again). Jobs are
independent (one episode each, seeded by its episode seed), so the result is the same whatever
the number of workers or the order in which they finish.

Workers are spawned processes (one libsumo simulation each, ``OMP_NUM_THREADS=1`` for torch), one
job at a time each; they ignore SIGINT, and Ctrl-C in the main process terminates them: what
finished is on disk. A worker that dies (libsumo can segfault) fails only its job (listed, driven
again by the next run) and is replaced.
"""

from __future__ import annotations

import collections
import dataclasses
import hashlib
import json
import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any, Callable

from gp3_ros import __version__
from gp3_ros.agents import POLICY_AGENTS, agent_driver, make_agent
from gp3_ros.core.config import to_dict
from gp3_ros.core.console import log
from gp3_ros.core.episodes import run_episodes
from gp3_ros.core.errors import Gp3Error, InputError
from gp3_ros.core.files import write_json_atomic
from gp3_ros.evaluation.conditions import ConditionLayer
from gp3_ros.evaluation.config import load_evaluation_config
from gp3_ros.evaluation.suites import Job
from gp3_ros.metrics.driving import route_metrics
from gp3_ros.rules.config import load_rules_config
from gp3_ros.world.user_demand import USER_DEMAND_VERSION, route_files_hash
from gp3_ros.world.world import DrivingWorld, load_world_config

ROUTES_DIR = "routes"


@dataclass
class RunSettings:
    """Everything the workers need besides the job, loaded ONCE in the main process (picklable):
    config files edited while a long evaluation runs cannot change or break it midway."""

    out_dir: str
    world_config: Any  # WorldConfig
    rules_config: Any  # RulesConfig
    conditions: dict  # name -> Condition
    hashes: dict = field(default_factory=dict)  # condition -> configuration hash
    #: the user's SUMO demand files replacing the generated demand (``--routes-file``), checked
    route_files: tuple = ()
    route_files_hash: str = ""  # their content hash (part of the configuration hash)
    #: agent label -> content hash of the policy file it drives with (learned agents only): a
    #: route driven by another model (a new shipped gp3.pt) is driven again
    model_hashes: dict = field(default_factory=dict)

    @classmethod
    def load(cls, out_dir: str | Path, world_config: str | Path | None = None,
             evaluation_config: str | Path | None = None,
             conditions: list[str] | None = None,
             route_files: tuple | list = (),
             model_hashes: dict | None = None) -> "RunSettings":
        """Load the configs (None: the shipped files) and hash them per condition used.
        ``route_files``: user demand files (already checked against every network driven)."""
        ecfg = load_evaluation_config(evaluation_config)
        files = tuple(str(Path(f).resolve()) for f in route_files)
        s = cls(str(out_dir), load_world_config(world_config), load_rules_config(),
                ecfg.condition_set, route_files=files,
                route_files_hash=route_files_hash(files) if files else "",
                model_hashes=dict(model_hashes or {}))
        for name in conditions if conditions is not None else list(ecfg.condition_set):
            s.hashes[name] = config_hash(s, name)
        return s


def config_hash(settings: RunSettings, condition: str) -> str:
    """Hash of everything besides the job that decides a route's outcome: world and rules
    config, the condition, the package version, and the content of the user's route files
    when there are any (without them the hash is what it was before route files existed)."""
    parts = {"world": to_dict(settings.world_config),
             "rules": to_dict(settings.rules_config),
             "condition": to_dict(settings.conditions[condition]),
             "version": __version__}
    if settings.route_files:
        parts["route_files"] = settings.route_files_hash
        parts["user_demand_version"] = USER_DEMAND_VERSION
    blob = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


# ---------------------------------------------------------------------------- one route
class _Worker:
    """Per-process caches: one world per (venue, density, driver, grip), the policies."""

    def __init__(self, settings: RunSettings) -> None:
        self.settings = settings
        self.worlds: dict = {}
        self.policies: dict = {}

    def world(self, job: Job, layer):
        # Routes are judged by their own time limit; no episode cap cuts them.
        cfg = layer.world_config(dataclasses.replace(self.settings.world_config,
                                                     max_episode_steps=10**9))
        driver = agent_driver(registry_name(job.agent))
        key = (job.net or job.town, job.density, driver, cfg.ego.max_accel, cfg.ego.max_decel)
        w = self.worlds.get(key)
        if w is None:
            w = self.worlds[key] = DrivingWorld(cfg, job.net or job.town, job.density,
                                                job.episode_seed, ego_driver=driver,
                                                rules_config=self.settings.rules_config,
                                                route_files=self.settings.route_files or None)
        return w

    def agent(self, job: Job, world):
        name = registry_name(job.agent)
        if name not in POLICY_AGENTS:
            return make_agent(name, job.episode_seed, world)
        key = (name, job.checkpoint, id(world))
        a = self.policies.get(key)
        if a is None:
            a = self.policies[key] = make_agent(name, job.episode_seed, world,
                                                checkpoint=job.checkpoint or None)
        return a

    def run(self, job: Job, write: bool = True) -> dict:
        """Drive ``job``; its route result, written to the results folder unless ``write`` is
        False (a Ray worker on another node: the driver writes it)."""
        t0 = time.perf_counter()
        layer = ConditionLayer(self.settings.conditions[job.condition], job.condition)
        world = self.world(job, layer)
        agent = self.agent(job, world)
        rec = drive_one_route(world, agent, layer, job.episode_seed, job.town)
        out = {"job": job.to_dict(), "record": rec.to_dict(), "metrics": route_metrics(rec),
               "config_hash": self.settings.hashes[job.condition],
               "model_hash": self.settings.model_hashes.get(job.agent, ""),
               # wall time of this route (and of building its world and agent when it is the
               # worker's first there): the cost figures, never part of the result compared
               "drive_s": round(time.perf_counter() - t0, 3)}
        if write:
            write_route_result(self.settings, job, out)
        return out

    def close(self) -> None:
        for w in self.worlds.values():
            w.close()
        self.worlds.clear()


def write_route_result(settings: RunSettings, job: Job, result: dict) -> None:
    """The one place a route result file is written (atomically)."""
    write_json_atomic(Path(settings.out_dir) / ROUTES_DIR / job.key, result, indent=1,
                      sort_keys=True)


def registry_name(label: str) -> str:
    """``gp3@1a2b3c`` (a user checkpoint) -> ``gp3``."""
    return label.split("@", 1)[0]


def drive_one_route(world, agent, layer, episode_seed: int, town: str = ""):
    """Reset ``world`` with ``episode_seed`` and drive its first mission route to its end; the
    metrics RouteRecord of that route. ``layer``: a ConditionLayer (perception, world changes)."""
    for ev in run_episodes(world, agent, [episode_seed], layer):
        if ev.routes:
            return ev.routes[0].to_record(town or world.town.name)
        if ev.done:  # the world logs every route end; this is a guard
            break
    raise RuntimeError(f"episode {episode_seed} ended without a route log")


_WORKER: _Worker | None = None


def one_torch_thread() -> tuple[str | None, int]:
    """One torch thread for this process; returns what to restore (``restore_torch_threads``):
    the previous OMP_NUM_THREADS and thread count (0: torch not loaded yet).

    A process that drives routes runs the policy on one observation a step: a second oneDNN
    thread gains nothing there and, on shared cores, waits on the first (a policy step took 59 ms
    with 2 threads against 15 ms with 1 beside two training runs). Parallelism is the workers'."""
    env = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "1"  # read by torch when a policy agent imports it
    torch = sys.modules.get("torch")
    if torch is None:
        return env, 0
    prev = torch.get_num_threads()
    torch.set_num_threads(1)
    return env, prev


def restore_torch_threads(saved: tuple[str | None, int]) -> None:
    env, threads = saved
    if env is None:
        os.environ.pop("OMP_NUM_THREADS", None)
    else:
        os.environ["OMP_NUM_THREADS"] = env
    torch = sys.modules.get("torch")
    if threads and torch is not None:
        torch.set_num_threads(threads)


def _init_worker(settings: RunSettings) -> None:
    """Worker process set-up: Ctrl-C goes to the main process only; one torch thread."""
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    one_torch_thread()
    _WORKER = _Worker(settings)


def _run_in_worker(job: Job, worker: "_Worker | None" = None, write: bool = True
                   ) -> tuple[str, Job, object]:
    """(status, job, result or message) of driving ``job`` on ``worker`` (default: this
    process's): ``ok``, ``fatal`` (a user error: stops the run) or ``error`` (this route only)."""
    try:
        return "ok", job, (worker or _WORKER).run(job, write=write)
    except Gp3Error as e:
        return "fatal", job, str(e)
    except Exception as e:  # one route's failure must not lose the others
        tb = traceback.extract_tb(e.__traceback__)
        where = f" ({tb[-1].filename.rsplit('/', 1)[-1]}:{tb[-1].lineno})" if tb else ""
        return "error", job, f"{type(e).__name__}: {e}{where}"


def _worker_main(settings: RunSettings, conn) -> None:
    """A worker process: drive the jobs that arrive on ``conn`` until it sends None."""
    _init_worker(settings)
    while True:
        job = conn.recv()
        if job is None:
            return
        conn.send(_run_in_worker(job))


def _run_parallel(todo: list[Job], settings: RunSettings, workers: int, handle) -> None:
    """Drive ``todo`` on ``workers`` spawned processes, one job each at a time. A worker that dies
    (libsumo can segfault) fails only the job it was driving and is replaced; Ctrl-C or an error
    terminates every worker (what finished is on disk)."""
    ctx = mp.get_context("spawn")

    def start() -> dict:
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker_main, args=(settings, child), daemon=True)
        proc.start()
        child.close()
        return {"proc": proc, "conn": parent, "job": None}

    queue = collections.deque(todo)
    pool = [start() for _ in range(min(workers, len(todo)))]
    try:
        while True:
            for i, w in enumerate(pool):
                if w["job"] is None and queue:
                    if not w["proc"].is_alive():  # died while idle
                        pool[i] = w = start()
                    job = queue.popleft()
                    try:
                        w["conn"].send(job)
                    except OSError:  # it died just now: the job goes back to the queue
                        queue.appendleft(job)
                        pool[i] = start()
                        continue
                    w["job"] = job
            busy = [w for w in pool if w["job"] is not None]
            if not busy:
                if queue:
                    continue
                break
            wait([w["conn"] for w in busy] + [w["proc"].sentinel for w in busy])
            for i, w in enumerate(pool):
                if w["job"] is None:
                    continue
                res = None
                if w["conn"].poll():
                    try:
                        res = w["conn"].recv()
                    except EOFError:
                        res = None
                if res is not None:
                    w["job"] = None
                    handle(*res)
                elif not w["proc"].is_alive():
                    job, code = w["job"], w["proc"].exitcode
                    w["conn"].close()
                    pool[i] = start()
                    handle("error", job, f"the worker process died (exit code {code}; a "
                                         f"negative code is the signal, e.g. -11 a segfault)")
        for w in pool:
            w["conn"].send(None)
        for w in pool:
            w["proc"].join(timeout=30)
    finally:
        for w in pool:
            if w["proc"].is_alive():
                w["proc"].terminate()
        for w in pool:
            w["proc"].join(timeout=10)


# ---------------------------------------------------------------------------- many routes
@dataclass
class RunOutcome:
    results: dict[str, dict] = field(default_factory=dict)  # job key -> route result
    failed: list[dict] = field(default_factory=list)  # {"job": ..., "error": ...}
    interrupted: bool = False
    reused: int = 0  # results found in the folder
    driven: int = 0  # results driven now
    wall_s: float = 0.0


def load_existing(jobs: list[Job], settings: RunSettings) -> tuple[dict[str, dict], int]:
    """Finished results in the folder for ``jobs`` with the current configuration hash;
    also how many were skipped because another configuration made them."""
    root = Path(settings.out_dir) / ROUTES_DIR
    done, stale = {}, 0
    for j in jobs:
        p = root / j.key
        if not p.is_file():
            continue
        try:
            res = json.loads(p.read_text())
        except (OSError, ValueError):
            continue  # unreadable: drive it again
        if (res.get("config_hash") != settings.hashes[j.condition]
                or res.get("model_hash", "") != settings.model_hashes.get(j.agent, "")):
            stale += 1
            continue
        done[j.key] = res
    return done, stale


def run_jobs(jobs: list[Job], settings: RunSettings, workers: int | None = 2,
             on_result: Callable[[dict, RunOutcome], None] | None = None,
             execute: Callable | None = None) -> RunOutcome:
    """Drive every job of ``jobs`` not yet in the results folder (module docstring).

    ``execute(todo, settings, workers, handle)``: another backend that drives the jobs left and
    hands each outcome to ``handle`` (``ray_runner.ray_executor``: Ray actors); None: ``workers``
    processes here. Every backend drives a job with the same ``_Worker``, so the results are the
    same.

    ``on_result(result, outcome)`` is called in the main process after each finished route
    (progress display). A user error in a worker (e.g. a missing model) stops the run and is
    raised as InputError; any other exception fails that route only (``outcome.failed``; a rerun
    tries it again). Ctrl-C stops the run with ``outcome.interrupted`` set.
    """
    t0 = time.perf_counter()
    out = RunOutcome()
    done, stale = load_existing(jobs, settings)
    if stale:
        log(f"evaluate: {stale} route results in {settings.out_dir} were made with another "
            f"configuration or model; driving them again")
    out.results.update(done)
    out.reused = len(done)
    todo = [j for j in jobs if j.key not in done]
    seen: set[str] = set()
    todo = [j for j in todo if not (j.key in seen or seen.add(j.key))]

    def handle(status: str, job: Job, payload) -> None:
        if status == "ok":
            out.results[job.key] = payload
            out.driven += 1
            if on_result is not None:
                on_result(payload, out)
        elif status == "fatal":
            raise InputError(payload)
        else:
            log(f"evaluate: route {job.key} failed: {payload}")
            out.failed.append({"job": job.to_dict(), "error": payload})

    try:
        if execute is not None:
            if todo:
                execute(todo, settings, workers, handle)
        elif (workers or 1) <= 1 or len(todo) <= 1:
            global _WORKER
            prev = _WORKER
            _WORKER = _Worker(settings)
            threads = one_torch_thread()
            try:
                for job in todo:
                    handle(*_run_in_worker(job))
            finally:
                _WORKER.close()
                _WORKER = prev
                restore_torch_threads(threads)
        else:
            _run_parallel(todo, settings, workers or 1, handle)
    except KeyboardInterrupt:
        out.interrupted = True
        # Workers may have written routes whose results had not reached us yet: the folder is
        # the truth, so the summary printed now counts exactly what a resumed run will reuse.
        on_disk, _ = load_existing(jobs, settings)
        out.driven += len(set(on_disk) - set(out.results))
        out.results.update(on_disk)
    out.wall_s = time.perf_counter() - t0
    return out
