"""A suite's figures from its route results: per cell, the mean and std over seeds.

``summarize`` is what ``gp3 evaluate --json`` prints and ``DIR/summary.json`` holds, and what
``gp3 report`` recomputes from the per-route records (it never trusts stored aggregates):

    {"suite", "agents", "seeds", "routes_per_cell", "results_dir", "complete", "interrupted",
     "n_routes", "n_routes_done", "failed", "conditions": {name: {group, description}},
     "cells": [{<cell keys>, "n_seeds", "n_routes", "aggregate": {...}, "std": {...}}],
     "routes": [{<job fields>, "record": {...}, "metrics": {...}}]}

``aggregate`` is the mean over seeds of :func:`gp3_ros.metrics.driving.aggregate` per seed (keys
``success_rate``, ``driving_score``, ``route_completion``, ``end_reach``, ``penalty_factor``,
``collision_<kind>_per_km``, ``vehicle_halts``, ``lights_met``, ``lights_passed``, ...), ``std`` the
sample standard deviation over seeds; ``n_routes`` / ``km_driven`` are totals.
"""

from __future__ import annotations

from gp3_ros.evaluation.suites import CELL_KEYS, Job
from gp3_ros.metrics.driving import RouteRecord, aggregate_seeds


def summarize(suite: str, jobs: list[Job], results: dict[str, dict], conditions: dict,
              **extra) -> dict:
    """The summary object (module docstring) of ``jobs`` with the ``results`` finished so far
    (job key -> route result). ``conditions``: the evaluation config's condition set."""
    from gp3_ros.core.config import to_dict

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
    out["cells"] = cells
    out["routes"] = routes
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
        cells.append({**dict(zip(keys, cell)), "n_seeds": len(by_seed),
                      "n_routes": sum(len(v) for v in by_seed.values()),
                      "aggregate": agg["mean"], "std": agg["std"]})
    return cells
