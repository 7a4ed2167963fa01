"""A suite's figures from its route results: per cell, the mean and std over seeds.

``summarize`` is what ``gp3 evaluate --json`` prints and ``DIR/summary.json`` holds, and what
``gp3 report`` recomputes from the per-route records (it never trusts stored aggregates):

    {"suite", "agents", "seeds", "routes_per_cell", "results_dir", "complete", "interrupted",
     "n_routes", "n_routes_done", "failed", "conditions": {name: {group, description}},
     "seconds_per_route": {agent: {"mean_s", "n_routes"}}, "paired": {...} (with a reference),
     "cells": [{<cell keys>, "n_seeds", "n_routes", "aggregate": {...}, "std": {...},
                "ci95": {"success_rate": [lo, hi], "driving_score": [lo, hi]}}],
     "routes": [{<job fields>, "record": {...}, "metrics": {...}}]}

``aggregate`` is the mean over seeds of :func:`gp3_ros.metrics.driving.aggregate` per seed (keys
``success_rate``, ``driving_score``, ``route_completion``, ``end_reach``, ``penalty_factor``,
``collision_<kind>_per_km``, ``vehicle_halts``, ``lights_met``, ``lights_passed``, ...), ``std`` the
sample standard deviation over seeds; ``n_routes`` / ``km_driven`` are totals. ``ci95`` is the 95 %
interval of the mean over the cell's routes (success: Wilson score; driving score: normal), what
the report's error bars show: with one route a seed a std over seeds spans 0-100 %.

With a reference agent (``gp3 evaluate --reference A``) the summary also holds ``paired``
(:func:`paired_comparison`): every other agent against the reference on the routes both drove,
route by route, so the traffic and the mission cancel out of the difference.
"""

from __future__ import annotations

import math

import numpy as np

from gp3_ros.core.config import to_dict
from gp3_ros.evaluation.suites import CELL_KEYS, Job
from gp3_ros.metrics.driving import (UNJUDGED_END_REASONS, RouteRecord, aggregate_seeds,
                                     route_metrics)

#: what makes two agents' routes the same route (the agent aside): the mission, the traffic and
#: SUMO's seed follow from the episode seed in one (venue, density, condition)
PAIR_KEYS = ("town", "density", "condition", "episode_seed")
#: the per-route metrics compared: success (0/1) and driving score
PAIRED_METRICS = ("success", "driving_score")


def summarize(suite: str, jobs: list[Job], results: dict[str, dict], conditions: dict,
              reference: str | None = None, **extra) -> dict:
    """The summary object (module docstring) of ``jobs`` with the ``results`` finished so far
    (job key -> route result). ``conditions``: the evaluation config's condition set;
    ``reference``: the agent the others are compared with route by route (``paired``)."""
    keys = CELL_KEYS[suite]
    planned: dict[tuple, int] = {}
    routes = []
    for j in jobs:
        cell = j.cell(suite)
        planned[cell] = planned.get(cell, 0) + 1
        res = results.get(j.key)
        if res is not None:
            routes.append({**j.to_dict(), "record": res["record"], "metrics": res["metrics"]})
    cells = cells_from_routes(suite, routes)
    for c in cells:
        c["n_routes_planned"] = planned[tuple(c[k] for k in keys)]
    agents = list(dict.fromkeys(j.agent for j in jobs))
    used = list(dict.fromkeys(j.condition for j in jobs))
    out = {"suite": suite, "agents": agents,
           "seeds": len({j.seed_index for j in jobs}),
           "routes_per_cell": max(planned.values()) if planned else 0,
           "n_routes": len(jobs), "n_routes_done": len(routes),
           "complete": len(routes) == len(jobs),
           "conditions": {k: {"group": conditions[k].group,
                              "description": conditions[k].description} for k in used},
           "condition_set": {k: to_dict(v) for k, v in conditions.items() if k in used}}
    out.update(extra)
    out["seconds_per_route"] = seconds_per_route(jobs, results)
    if reference is not None:
        out["paired"] = paired_comparison(routes, reference)
    out["cells"] = cells
    out["routes"] = routes
    return out


def seconds_per_route(jobs: list[Job], results: dict[str, dict]) -> dict[str, dict]:
    """Agent -> mean wall seconds a route took to drive (``drive_s`` of each route result; the
    routes reused from an earlier run count with their own time), and how many routes."""
    by: dict[str, list[float]] = {}
    for j in jobs:
        t = results.get(j.key, {}).get("drive_s")
        if t is not None:
            by.setdefault(j.agent, []).append(float(t))
    return {a: {"mean_s": round(sum(v) / len(v), 2), "n_routes": len(v)} for a, v in by.items()}


def _diff_stats(d: np.ndarray, agent: np.ndarray, ref: np.ndarray) -> dict:
    """Mean of the paired differences ``d``, its standard error (sample std / sqrt(n)) and their
    ratio (None where the SE is 0 or undefined: no variation, or fewer than 2 pairs)."""
    n = len(d)
    mean = float(d.mean()) if n else 0.0
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else None
    return {"agent_mean": float(agent.mean()) if n else 0.0,
            "reference_mean": float(ref.mean()) if n else 0.0,
            "mean_diff": mean, "se": se,
            "diff_over_se": mean / se if se else None}


def paired_comparison(routes: list[dict], reference: str) -> dict:
    """Every agent of ``routes`` against ``reference`` on the routes both drove (``PAIR_KEYS``):
    per metric of ``PAIRED_METRICS`` the mean over routes of agent minus reference, its standard
    error and the ratio, over all pairs and per (town, density). Routes an episode cap cut
    (``UNJUDGED_END_REASONS``) are left out of the pairs, as out of the aggregates."""
    by_agent: dict[str, dict[tuple, dict]] = {}
    for r in routes:
        if r["record"].get("end_reason") in UNJUDGED_END_REASONS:
            continue
        by_agent.setdefault(r["agent"], {})[tuple(r[k] for k in PAIR_KEYS)] = r["metrics"]
    ref = by_agent.get(reference, {})
    out: dict = {"reference": reference, "pair_keys": list(PAIR_KEYS),
                 "metrics": list(PAIRED_METRICS), "agents": {}}
    for agent, mine in by_agent.items():
        if agent == reference:
            continue
        common = [k for k in mine if k in ref]  # in the order the routes were listed
        groups: dict[tuple, list[tuple]] = {}
        for k in common:
            groups.setdefault((k[0], k[1]), []).append(k)

        def stats(keys: list[tuple]) -> dict:
            res: dict = {"n_pairs": len(keys)}
            for m in PAIRED_METRICS:
                a = np.array([float(mine[k][m]) for k in keys])
                b = np.array([float(ref[k][m]) for k in keys])
                res[m] = _diff_stats(a - b, a, b)
            return res

        out["agents"][agent] = {**stats(common), "unpaired": len(mine) - len(common),
                                "by_venue": [{"town": t, "density": d, **stats(keys)}
                                             for (t, d), keys in groups.items()]}
    return out


def cells_from_routes(suite: str, routes: list[dict]) -> list[dict]:
    """Recompute the cells of a summary from its ``routes`` (what ``gp3 report`` uses)."""
    keys = CELL_KEYS[suite]
    order: dict[tuple, dict[int, list[RouteRecord]]] = {}
    for r in routes:
        cell = tuple(r[k] for k in keys)
        order.setdefault(cell, {}).setdefault(int(r["seed_index"]), []).append(
            RouteRecord.from_dict(r["record"]))
    cells = []
    for cell, by_seed in order.items():
        agg = aggregate_seeds(by_seed)
        judged = [route_metrics(r) for v in by_seed.values() for r in v
                  if r.end_reason not in UNJUDGED_END_REASONS]
        cells.append({**dict(zip(keys, cell)), "n_seeds": len(by_seed),
                      "n_routes": sum(len(v) for v in by_seed.values()),
                      "aggregate": agg["mean"], "std": agg["std"],
                      "ci95": {"success_rate": wilson_interval(
                                   sum(bool(m["success"]) for m in judged), len(judged)),
                               "driving_score": mean_interval(
                                   [float(m["driving_score"]) for m in judged])}})
    return cells


#: the normal quantile of a two-sided 95 % interval
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> list[float]:
    """95 % Wilson score interval of a success rate over ``n`` routes ([lo, hi]; [0, 1] for no
    route). Unlike mean +- z SE it is never a zero-width interval at 0 % or 100 %."""
    if n <= 0:
        return [0.0, 1.0]
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return [max(0.0, centre - half), min(1.0, centre + half)]


def mean_interval(values: list[float], z: float = Z95) -> list[float]:
    """95 % normal interval of the mean over routes: mean +- z x std / sqrt(n) ([mean, mean] for
    one route; [0, 0] for none)."""
    if not values:
        return [0.0, 0.0]
    a = np.asarray(values, float)
    m = float(a.mean())
    half = z * float(a.std(ddof=1)) / math.sqrt(len(a)) if len(a) > 1 else 0.0
    return [m - half, m + half]
