"""The benchmark suites as lists of route jobs, and how their routes group into table cells.

A job is one mission route: the first route of one world episode (``reset(episode_seed)``), driven
by one agent under one condition until it ends (arrival, an infraction, or its time limit). Route
``i`` of evaluation seed ``k`` is episode seed ``base + k * seed_stride + i``: that seed fixes the
mission route, the background demand variant and SUMO's seed, so every agent and every condition
drives exactly the same routes in the same traffic (paired comparisons), and a job's result never
depends on which worker ran it or what ran before it.

Suites (config/evaluation.yaml; docs/evaluation.md):

- ``leaderboard``: every town x ``routes`` routes, one density and condition (paper Tables 1, 5).
- ``nocrash``: a training town and a new town x densities x condition groups ``training`` /
  ``new``; route ``i`` of seed ``k`` drives the group's ``(k x routes + i) mod n``-th condition,
  so every condition of the group is driven (paper Table 3).
- ``conditions``: towns x the eight conditions (paper Table 2).
- ``comparison``: the training towns x densities, plus unseen maps (``nets``), one condition:
  agents against a reference route by route (summary.paired_comparison; its own ``seeds``).

A cell is what one table entry aggregates: the routes of one agent (and checkpoint) in one
(town, density, condition or condition group); its figures are the mean and the std over seeds.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import asdict, dataclass
from pathlib import Path

from gp3_ros.core.errors import InputError
from gp3_ros.evaluation.config import SUITE_NAMES, EvaluationConfig, resolve_net_path

#: job fields that define a table cell, per suite (the density too, so routes driven in other
#: traffic, e.g. a user's demand file, never mix into a cell of the suite's own traffic)
CELL_KEYS = {
    "leaderboard": ("agent", "town", "density"),
    "nocrash": ("agent", "town_role", "town", "density", "group"),
    "conditions": ("agent", "town", "density", "group", "condition"),
    "comparison": ("agent", "town", "density"),
}


@dataclass(frozen=True)
class Job:
    """One route to drive (module docstring)."""

    agent: str  # the agent's registry name (with ``@<checkpoint hash>`` for a user checkpoint)
    town: str  # town name (a user network: its name, ``net`` holds the path)
    density: str
    condition: str
    episode_seed: int
    seed_index: int  # k: the evaluation seed
    route_index: int  # i: the route within the seed
    net: str = ""  # path of a user .net.xml ("" for a shipped town)
    group: str = ""  # the condition's group (training / new)
    town_role: str = ""  # nocrash: "train" or "new"
    checkpoint: str = ""  # a user checkpoint path ("" for the shipped model)

    @property
    def key(self) -> str:
        """Relative path of this job's result file: everything its outcome depends on."""
        return (f"{_safe(self.agent)}/{_safe(self.town)}/{self.density}/{self.condition}/"
                f"seed{self.episode_seed}.json")

    def cell(self, suite: str) -> tuple:
        d = asdict(self)
        return tuple(d[k] for k in CELL_KEYS[suite])

    def to_dict(self) -> dict:
        return asdict(self)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.@+-]", "_", name)


def checkpoint_tag(path: str | Path) -> str:
    """A short content hash of a checkpoint file (results of two checkpoints never mix)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"--checkpoint {path} does not exist or is not a file")
    try:
        h = hashlib.sha256(p.read_bytes()).hexdigest()[:10]
    except OSError as e:
        raise InputError(f"--checkpoint {path} cannot be read ({e.strerror})") from None
    return h


@dataclass(frozen=True)
class Venue:
    """A place to drive: a shipped town or a user network."""

    town: str
    net: str = ""


def build_jobs(suite: str, cfg: EvaluationConfig, agents: list[tuple[str, str, str]],
               base_seed: int = 0, towns: list[Venue] | None = None, routes: int | None = None,
               seeds: int | None = None, density: str | None = None,
               conditions: list[str] | None = None, nets: list[Venue] | None = None
               ) -> list[Job]:
    """Every route job of ``suite`` in a stable order (seed-major, so an interrupted run has
    whole seeds first). ``agents``: (label, registry name, checkpoint path or "").
    ``towns`` overrides the suite's towns (``nocrash``: ``[train, new]``); ``routes``, ``seeds``,
    ``density`` (leaderboard / conditions / comparison's towns) and ``conditions`` override the
    config; ``nets`` (comparison) the unseen maps (None: the config's, by :func:`net_venues`)."""
    if suite not in SUITE_NAMES:
        raise InputError(f"--suite {suite!r} is not known (known: {', '.join(SUITE_NAMES)})")
    n_seeds = (cfg.comparison.seeds if suite == "comparison" else cfg.seeds) \
        if seeds is None else seeds
    cells: list[tuple[Venue, str, str, str, str]] = []  # venue, density, condition, group, role
    n_routes_of: dict[Venue, int] = {}  # routes per seed where a venue has its own count
    if suite == "comparison":
        s = cfg.comparison
        names = list(conditions) if conditions else [s.condition]
        for v in towns or [Venue(t) for t in s.towns]:
            for d in [density] if density else list(s.densities):
                for name in names:
                    cells.append((v, d, name, _group(cfg, name), ""))
        for v in net_venues(s.nets) if nets is None else nets:
            n_routes_of[v] = s.net_routes if routes is None else routes
            for name in names:
                cells.append((v, density or s.net_density, name, _group(cfg, name), ""))
        n_routes = s.routes
    elif suite == "leaderboard":
        s = cfg.leaderboard
        venues = towns or [Venue(t) for t in (s.towns or _all_towns())]
        cond = s.condition if not conditions else None
        names = [cond] if cond else list(conditions)
        for v in venues:
            for name in names:
                cells.append((v, density or s.density, name, _group(cfg, name), ""))
        n_routes = s.routes
    elif suite == "conditions":
        s = cfg.conditions
        venues = towns or [Venue(t) for t in s.towns]
        names = list(conditions) if conditions else list(cfg.condition_set)
        for v in venues:
            for name in names:
                cells.append((v, density or s.density, name, _group(cfg, name), ""))
        n_routes = s.routes
    else:
        s = cfg.nocrash
        if towns is not None and len(towns) != 2:
            raise InputError(f"the nocrash suite takes a training and a new town, not "
                             f"{len(towns)} ({', '.join(v.town for v in towns)})")
        venues = towns or [Venue(s.train_town), Venue(s.new_town)]
        dens = [density] if density else list(s.densities)
        for role, v in zip(("train", "new"), venues):
            for d in dens:
                for g in ("training", "new"):
                    cells.append((v, d, "", g, role))
        n_routes = s.routes
    n_routes = n_routes if routes is None else routes
    if n_routes > cfg.seed_stride:
        raise InputError(f"--routes {n_routes} exceeds seed_stride = {cfg.seed_stride}")
    jobs = []
    for k in range(n_seeds):
        for label, name, ckpt in agents:
            for venue, dens_name, cond, group, role in cells:
                members = cfg.group(group) if suite == "nocrash" else [cond]
                for i in range(n_routes_of.get(venue, n_routes)):
                    # a group's conditions in turn, counted over all seeds: every condition is
                    # driven even when a cell has fewer routes per seed than conditions
                    jobs.append(Job(agent=label, town=venue.town, density=dens_name,
                                    condition=members[(k * n_routes + i) % len(members)],
                                    episode_seed=base_seed + k * cfg.seed_stride + i,
                                    seed_index=k, route_index=i, net=venue.net, group=group,
                                    town_role=role, checkpoint=ckpt))
    return jobs


def net_venues(paths: list[str]) -> list[Venue]:
    """Configured network paths (``resolve_net_path``) as venues, each checked and named as
    ``--net`` does (``town_from_net``: a missing or broken file is a one-line InputError)."""
    from gp3_ros.world.towns import town_from_net  # deferred: SUMO checks the network once

    out = []
    for p in paths:
        path = resolve_net_path(p)
        out.append(Venue(town_from_net(path).name, str(path)))
    return out


def _group(cfg: EvaluationConfig, name: str) -> str:
    c = cfg.condition_set.get(name)
    if c is None:
        raise InputError(f"--condition {name!r} is not known (known: "
                         f"{', '.join(cfg.condition_set)})")
    return c.group


def _all_towns() -> list[str]:
    # deferred: `gp3 --help` imports this module (see gp3_ros/cli/main.py)
    from gp3_ros.world.towns import TOWN_NAMES

    return list(TOWN_NAMES)
