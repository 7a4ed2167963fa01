"""The results report: Markdown tables laid out like the paper's and bar plots with error bars.

Input: evaluation summaries (``gp3 evaluate --out DIR`` folders or ``--json`` outputs). Figures are
recomputed from the per-route records they hold (never from stored aggregates); several summaries
of one suite are merged (one route counted once). Tables:

- leaderboard: SR (%) and DS per town per agent (paper Table 1) and, per agent, every metric per
  town (paper Table 5);
- conditions: SR (%) per condition per town and agent (paper Table 2);
- nocrash: per agent and density, every metric for the training / new town under training / new
  conditions (paper Table 3).

- comparison: SR (%) and DS per agent and venue with their 95 % intervals over routes, and every
  agent against the reference route by route (the mean paired difference, its standard error
  and their ratio; summary.paired_comparison).

Table entries are ``mean ± std`` over seeds (comparison: the mean and its 95 % interval over
routes). Plots: one PNG per suite, bars of the success rate with its 95 % Wilson interval over the
cell's routes as error bars (not a spread over seeds, which is meaningless for one route a seed;
matplotlib, Agg backend). By default the report shows only the agents that ship (the installed
``models/policy/*.pt`` and the follower and autopilot references); the routes of others (a user
checkpoint ``gp3@<hash>``, ``random``, a model no longer shipped) are left out, and named.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_atomic
from gp3_ros.evaluation.summary import cells_from_routes, paired_comparison

#: the reference agents that ship beside the learned models
REFERENCE_AGENTS = ("follower", "autopilot")

#: the paper's detailed rows: (label, aggregate key, scale, decimals)
METRIC_ROWS = [
    ("End Reach (%)", "end_reach", 100.0, 1),
    ("Success Rate (%)", "success_rate", 100.0, 1),
    ("Driving Score", "driving_score", 1.0, 3),
    ("Penalty Factor", "penalty_factor", 1.0, 3),
    ("Score Route", "route_completion", 1.0, 3),
    ("Layout crash (/km)", "collision_layout_per_km", 1.0, 3),
    ("Walker crash (/km)", "collision_pedestrian_per_km", 1.0, 3),
    ("Vehicle crash (/km)", "collision_vehicle_per_km", 1.0, 3),
    ("Red lights (/km)", "red_light_per_km", 1.0, 3),
    ("Vehicle halt (per route)", "vehicle_halts", 1.0, 2),
    ("Lights met (per route)", "lights_met", 1.0, 2),
    ("Lights passed (per route)", "lights_passed", 1.0, 2),
]
_ROUTE_ID = ("agent", "town", "density", "condition", "episode_seed")


def load_summaries(paths: list[str | Path]) -> dict[str, dict]:
    """suite -> merged summary (``routes`` deduplicated, ``condition_set`` merged)."""
    merged: dict[str, dict] = {}
    for p in map(Path, paths):
        f = p / "summary.json" if p.is_dir() else p
        if not f.is_file():
            raise InputError(f"{p}: no evaluation summary (expected a gp3 evaluate --out folder "
                             f"or its --json output)")
        try:
            s = json.loads(f.read_text())
        except (OSError, ValueError):
            raise InputError(f"{f}: not a readable JSON evaluation summary") from None
        if not isinstance(s, dict) or "suite" not in s or "routes" not in s:
            raise InputError(f"{f}: not a gp3 evaluate summary (no 'suite' / 'routes')")
        m = merged.setdefault(s["suite"], {"suite": s["suite"], "routes": {}, "conditions": {},
                                           "sources": [], "reference": None})
        m["sources"].append(str(f))
        m["reference"] = m["reference"] or (s.get("paired") or {}).get("reference")
        m["conditions"].update(s.get("conditions", {}))
        for r in s["routes"]:
            m["routes"][tuple(r[k] for k in _ROUTE_ID)] = r
    for m in merged.values():
        m["routes"] = list(m["routes"].values())
        m["cells"] = cells_from_routes(m["suite"], m["routes"])
    return merged


def shipped_agents() -> list[str]:
    """The agents a user of this install gets: the learned models whose ``models/policy/*.pt``
    is installed, then the follower and autopilot references."""
    from gp3_ros.policy.checkpoint import SHIPPED_POLICIES, policy_path  # deferred: numpy etc.

    return [n for n in SHIPPED_POLICIES if policy_path(n).is_file()] + list(REFERENCE_AGENTS)


def keep_agents(merged: dict[str, dict], agents: list[str]) -> list[str]:
    """Drop the routes of every agent not in ``agents`` (cells recomputed); the names dropped."""
    dropped: list[str] = []
    for m in merged.values():
        gone = _uniq(r["agent"] for r in m["routes"] if r["agent"] not in agents)
        dropped += [a for a in gone if a not in dropped]
        m["routes"] = [r for r in m["routes"] if r["agent"] in agents]
        m["cells"] = cells_from_routes(m["suite"], m["routes"])
    return dropped


def _fmt(cell: dict | None, key: str, scale: float = 1.0, nd: int = 1) -> str:
    if cell is None:
        return "-"
    m, s = cell["aggregate"][key] * scale, cell["std"][key] * scale
    return f"{m:.{nd}f} ± {s:.{nd}f}" if cell["n_seeds"] > 1 else f"{m:.{nd}f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def _uniq(values) -> list:
    return list(dict.fromkeys(values))


def _note(s: dict) -> str:
    seeds = sorted({c["n_seeds"] for c in s["cells"]})
    n = sorted({c["n_routes"] for c in s["cells"]})
    return (f"{len(s['routes'])} routes; per cell {'/'.join(map(str, n))} routes over "
            f"{'/'.join(map(str, seeds))} seed(s); entries mean ± std over seeds.")


def _venues(cells: list[dict]) -> dict[tuple, str]:
    """(town, density) -> column label: the town, with the density in brackets where it is not
    the traffic most of the suite's routes drove in (another --density, a user's demand file)."""
    usual = Counter(c["density"] for c in cells).most_common(1)[0][0] if cells else ""
    return {v: (v[0] if v[1] == usual else f"{v[0]} ({v[1]})")
            for v in _uniq((c["town"], c["density"]) for c in cells)}


def leaderboard_tables(s: dict) -> str:
    labels = _venues(s["cells"])
    cells = {(c["agent"], labels[c["town"], c["density"]]): c for c in s["cells"]}
    agents, towns = _uniq(c["agent"] for c in s["cells"]), list(labels.values())
    header = ["agent"] + [f"{t} {m}" for t in towns for m in ("SR %", "DS")]
    rows = [[a] + [v for t in towns for v in (_fmt(cells.get((a, t)), "success_rate", 100, 1),
                                              _fmt(cells.get((a, t)), "driving_score", 1, 2))]
            for a in agents]
    parts = ["### Leaderboard: success rate and driving score per town (paper Table 1)", "",
             _note(s), "", _table(header, rows)]
    ref = s.get("reference")
    if ref and any(r["agent"] == ref for r in s["routes"]):
        parts += ["", paired_table(s["routes"], ref)]
    for a in agents:
        rows = [[label] + [_fmt(cells.get((a, t)), key, sc, nd) for t in towns]
                for label, key, sc, nd in METRIC_ROWS]
        parts += ["", f"#### {a}: every metric per town (paper Table 5)", "",
                  _table(["metric"] + towns, rows)]
    return "\n".join(parts)


def conditions_table(s: dict) -> str:
    labels = _venues(s["cells"])
    cells = {(c["agent"], labels[c["town"], c["density"]], c["condition"]): c
             for c in s["cells"]}
    agents = _uniq(c["agent"] for c in s["cells"])
    towns = list(labels.values())
    conds = _uniq(c["condition"] for c in s["cells"])
    groups = {c["condition"]: c["group"] for c in s["cells"]}
    header = ["condition", "group"] + [f"{t} {a}" for a in agents for t in towns]
    rows = [[k, groups[k]] + [_fmt(cells.get((a, t, k)), "success_rate", 100, 1)
                              for a in agents for t in towns] for k in conds]
    desc = [f"- `{k}` ({groups[k]}): {s['conditions'].get(k, {}).get('description', '')}"
            for k in conds]
    return "\n".join(["### Conditions: success rate (%) per condition and town (paper Table 2)",
                      "", _note(s), "", _table(header, rows), ""] + desc)


def nocrash_tables(s: dict) -> str:
    cells = {(c["agent"], c["town_role"], c["density"], c["group"]): c for c in s["cells"]}
    towns = {c["town_role"]: c["town"] for c in s["cells"]}
    agents = _uniq(c["agent"] for c in s["cells"])
    dens = _uniq(c["density"] for c in s["cells"])
    cols = [(r, g) for r in ("train", "new") if r in towns for g in ("training", "new")]
    header = ["metric"] + [f"{towns[r]} ({r} town), {g} conditions" for r, g in cols]
    parts = ["### NoCrash ablation: training / new town x training / new conditions "
             "(paper Table 3)", "", _note(s), "",
             "Success rate (%) per agent and density:", "",
             _table(["agent", "density"] + [f"{towns[r]} {g} cond." for r, g in cols],
                    [[a, d] + [_fmt(cells.get((a, r, d, g)), "success_rate", 100, 1)
                               for r, g in cols]
                     for a in agents for d in dens
                     if any((a, r, d, g) in cells for r, g in cols)])]
    for a in agents:
        for d in dens:
            if not any((a, r, d, g) in cells for r, g in cols):
                continue
            rows = [[label] + [_fmt(cells.get((a, r, d, g)), key, sc, nd) for r, g in cols]
                    for label, key, sc, nd in METRIC_ROWS]
            parts += ["", f"#### {a}, {d} traffic", "", _table(header, rows)]
    return "\n".join(parts)


def _ci(cell: dict | None, key: str, scale: float, nd: int) -> str:
    if cell is None:
        return "-"
    lo, hi = (v * scale for v in cell["ci95"][key])
    return f"{cell['aggregate'][key] * scale:.{nd}f} [{lo:.{nd}f}, {hi:.{nd}f}]"


def _signed(d: dict, scale: float, nd: int) -> str:
    se = "-" if d["se"] is None else f"{d['se'] * scale:.{nd}f}"
    z = "-" if d["diff_over_se"] is None else f"{d['diff_over_se']:+.2f}"
    return f"{d['mean_diff'] * scale:+.{nd}f} ± {se} ({z})"


def paired_table(routes: list[dict], reference: str) -> str:
    """Every agent against ``reference`` on the routes both drove: SR (points) and DS, the mean
    paired difference ± its standard error (difference / SE); over all routes, then per venue."""
    p = paired_comparison(routes, reference)
    if not p["agents"]:
        return ""
    header = ["agent", "routes", f"SR % agent / {reference}", "SR diff (points) ± SE (diff/SE)",
              f"DS agent / {reference}", "DS diff ± SE (diff/SE)"]

    def row(first: list[str], st: dict) -> list[str]:
        return first + [str(st["n_pairs"]),
                        f"{100 * st['success']['agent_mean']:.1f} / "
                        f"{100 * st['success']['reference_mean']:.1f}",
                        _signed(st["success"], 100.0, 1),
                        f"{st['driving_score']['agent_mean']:.3f} / "
                        f"{st['driving_score']['reference_mean']:.3f}",
                        _signed(st["driving_score"], 1.0, 3)]

    overall = [row([agent], a) for agent, a in p["agents"].items()]
    venues = [row([agent, f"{v['town']} {v['density']}"], v)
              for agent, a in p["agents"].items() for v in a["by_venue"]]
    return "\n".join([f"Paired against `{reference}`: on each route both drove (same mission, "
                      f"traffic and SUMO seed) the agent's success (0/1) and driving score minus "
                      f"the reference's; the mean difference ± its standard error (std of the "
                      f"differences / sqrt(routes)) and their ratio. A ratio of 2 or more is a "
                      f"difference the routes can tell.", "", _table(header, overall), "",
                      "Per venue:", "", _table(header[:1] + ["venue"] + header[1:], venues)])


def comparison_tables(s: dict) -> str:
    labels = _venues(s["cells"])
    cells = {(c["agent"], labels[c["town"], c["density"]]): c for c in s["cells"]}
    agents, venues = _uniq(c["agent"] for c in s["cells"]), list(labels.values())
    n = {v: max((c["n_routes"] for (a, vv), c in cells.items() if vv == v), default=0)
         for v in venues}
    header = ["agent"] + [f"{v} {m}" for v in venues for m in ("SR %", "DS")]
    rows = [[a] + [x for v in venues for x in (_ci(cells.get((a, v)), "success_rate", 100, 1),
                                               _ci(cells.get((a, v)), "driving_score", 1, 3))]
            for a in agents]
    parts = ["### Comparison: the same routes for every agent", "",
             f"{len(s['routes'])} routes (per agent: "
             + ", ".join(f"{v} {n[v]}" for v in venues)
             + "); entries: the mean over routes and its 95 % interval (SR: Wilson; DS: normal).",
             "", _table(header, rows)]
    ref = s.get("reference")
    if ref and any(r["agent"] == ref for r in s["routes"]):
        parts += ["", paired_table(s["routes"], ref)]
    return "\n".join(parts)


def _bars(path: Path, categories: list[str], series: dict[str, tuple[list, list]],
          ylabel: str, title: str) -> None:
    """Grouped bars; ``series``: label -> (heights, [below, above] error lengths per bar)."""
    import matplotlib  # deferred: matplotlib is slow to import, and only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = max(1, len(series))
    width = 0.8 / n
    x = np.arange(len(categories))
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(categories) * max(1, n / 2) + 2), 4.0))
    for i, (label, (means, errs)) in enumerate(series.items()):
        ax.bar(x + (i - (n - 1) / 2) * width, means, width, yerr=np.array(errs).T.reshape(2, -1),
               capsize=3, label=label)
    ax.set_xticks(x)
    ax.set_xticklabels(categories, rotation=30 if len(categories) > 6 else 0, ha="right"
                       if len(categories) > 6 else "center")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 105)
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    try:
        write_atomic(path, lambda f: fig.savefig(f, dpi=110, format="png"))
    finally:
        plt.close(fig)


def _series(cells: dict, agents: list, cats: list, key_of) -> dict[str, tuple[list, list]]:
    """Per agent the success rate (%) of each category and its 95 % interval over routes as
    [below, above] error lengths."""
    out = {}
    for a in agents:
        got = [cells.get(key_of(a, c)) for c in cats]
        means, errs = [], []
        for g in got:
            if g is None:  # a cell the agent did not drive is no bar (NaN), not a bar at 0 %
                means.append(float("nan"))
                errs.append([0.0, 0.0])
                continue
            m = 100 * g["aggregate"]["success_rate"]
            lo, hi = (100 * v for v in g["ci95"]["success_rate"])
            means.append(m)
            errs.append([max(0.0, m - lo), max(0.0, hi - m)])
        out[a] = (means, errs)
    return out


def plot_suite(s: dict, out_dir: Path) -> Path:
    """One PNG per suite: success-rate bars with their 95 % interval over routes."""
    suite, cs = s["suite"], s["cells"]
    agents = _uniq(c["agent"] for c in cs)
    path = out_dir / f"{suite}_success_rate.png"
    labels = _venues(cs)
    if suite in ("leaderboard", "comparison"):
        towns = list(labels.values())
        cells = {(c["agent"], labels[c["town"], c["density"]]): c for c in cs}
        _bars(path, towns, _series(cells, agents, towns, lambda a, t: (a, t)),
              "success rate (%)",
              f"{suite.capitalize()}: success rate per town (95 % interval over routes)")
    elif suite == "conditions":
        cats = _uniq((labels[c["town"], c["density"]], c["condition"]) for c in cs)
        cells = {(c["agent"], labels[c["town"], c["density"]], c["condition"]): c for c in cs}
        _bars(path, [f"{t}\n{k}" for t, k in cats],
              _series(cells, agents, cats, lambda a, c: (a, *c)),
              "success rate (%)",
              "Conditions: success rate per town and condition (95 % interval over routes)")
    else:
        cats = _uniq((c["town"], c["town_role"], c["density"], c["group"]) for c in cs)
        cells = {(c["agent"], c["town"], c["town_role"], c["density"], c["group"]): c
                 for c in cs}
        _bars(path, [f"{t} {d}\n{g} cond." for t, r, d, g in cats],
              _series(cells, agents, cats, lambda a, c: (a, *c)),
              "success rate (%)",
              "NoCrash: success rate (95 % interval over routes)")
    return path


def write_report(paths: list[str | Path], out_dir: str | Path, title: str = "Evaluation results",
                 agents: list[str] | None = None, reference: str | None = None) -> dict:
    """Write ``out_dir/report.md`` and one PNG per suite; returns what was written and the cells.
    ``agents``: the agents shown (None: :func:`shipped_agents`; ``["*"]``: every one);
    ``reference``: the agent the
    others are compared with route by route (None: the one each summary was run with)."""
    merged = load_summaries(paths)
    dropped = [] if agents == ["*"] else keep_agents(
        merged, shipped_agents() if agents is None else list(agents))
    for m in merged.values():
        m["reference"] = reference or m["reference"]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections, figures = [f"# {title}", "",
                         "Generated by `gp3 report` from: "
                         + ", ".join(f"`{src}`" for m in merged.values()
                                     for src in m["sources"]) + ".",
                         "SR: success rate (route completed without a collision), DS: driving "
                         "score (route completion x penalty factor); definitions in "
                         "docs/evaluation.md. Error bars: the 95 % interval over the cell's "
                         "routes."], []
    if dropped:
        sections.append("Left out (not shipped" + (")" if agents is None else
                                                   ", not asked for)")
                        + ": " + ", ".join(f"`{a}`" for a in dropped) + ".")
    writers = {"leaderboard": leaderboard_tables, "nocrash": nocrash_tables,
               "conditions": conditions_table, "comparison": comparison_tables}
    for suite in ("comparison", "leaderboard", "nocrash", "conditions"):
        s = merged.get(suite)
        if s is None or not s["cells"]:
            continue
        fig = plot_suite(s, out)
        figures.append(str(fig))
        sections += ["", writers[suite](s), "", f"![{suite}]({fig.name})"]
    report = out / "report.md"
    write_atomic(report, "\n".join(sections) + "\n")
    return {"report": str(report), "figures": figures, "agents_left_out": dropped,
            "suites": {k: {"n_routes": len(v["routes"]), "cells": v["cells"],
                           **({"paired": paired_comparison(v["routes"], v["reference"])}
                              if v["reference"] else {})}
                       for k, v in merged.items()}}
