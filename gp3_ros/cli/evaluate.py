"""``gp3 evaluate``: run a benchmark suite (leaderboard, nocrash, conditions, comparison) for
some agents.

Every route is the first mission route of one world episode; route i of evaluation seed k drives
episode seed ``--seed + k * seed_stride + i``, so every agent and condition drives the same routes
in the same traffic. Each finished route is written at once into ``--out DIR`` (default
``runs/evaluate/<suite>``); a rerun with the same ``--out`` continues where the last one stopped,
and more agents or routes can be added to a folder later. Workers run in parallel (one SUMO each).
``--json`` prints one object (``cells``: per agent and table cell the mean and std over seeds of
the driving metrics, ``routes``: every finished route); Ctrl-C keeps and prints what finished.
``--routes-file`` replaces the generated background demand by the user's own SUMO route files
(checked against every network driven; a changed file re-drives the routes made with it).
A learned agent's results carry the content hash of its model file: after a new shipped model
(or another checkpoint) its routes are driven again. ``gp3 report DIR`` turns the folder into
the paper's tables and plots. ``--reference AGENT`` compares every other agent with it route
by route (``paired``: the mean paired difference of success and driving score, its standard
error and their ratio; the ``comparison`` suite's default reference is in the config).
``--backend ray`` drives the same jobs on Ray actors (``--ray-address`` of a cluster; default a
local instance), with the same results. Suites and conditions:
config/evaluation.yaml and docs/evaluation.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from gp3_ros.agents import AGENT_NAMES, POLICY_AGENTS
from gp3_ros.cli.common import (add_json_flag, add_quiet_flag, emit_json, int_range, log,
                                progress_enabled, seed_int, set_quiet)
from gp3_ros.core.console import progress_bar
from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_json_atomic
from gp3_ros.evaluation.config import load_evaluation_config
from gp3_ros.evaluation.suites import CELL_KEYS, Venue, build_jobs, checkpoint_tag
from gp3_ros.policy.checkpoint import SHIPPED_POLICIES, policy_path

SUITES = ("leaderboard", "nocrash", "conditions", "comparison")
BACKENDS = ("local", "ray")


def register(sub) -> None:
    p = sub.add_parser("evaluate", help="benchmark suites: leaderboard, nocrash, conditions",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suite", required=True, choices=SUITES, help="which suite")
    p.add_argument("--reference", default=None, metavar="AGENT",
                   help="compare every other agent with this one, route by route (one of the "
                        "--agent names; comparison suite default: config's reference when it "
                        "is among them)")
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local worker processes (default) or Ray actors")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="--backend ray: the Ray cluster to join (e.g. ray://head:10001 or "
                        "auto); default: start a local Ray instance")
    p.add_argument("--agent", dest="agents", action="append", choices=AGENT_NAMES,
                   metavar="AGENT", help=f"agent to evaluate, repeatable ({', '.join(AGENT_NAMES)})"
                                         "; default autopilot")
    p.add_argument("--checkpoint", type=Path, default=None,
                   help="a policy checkpoint for the one learned agent given (instead of its "
                        "shipped model)")
    p.add_argument("--towns", nargs="+", default=None, metavar="TOWN",
                   help="towns instead of the suite's (nocrash: TRAIN NEW)")
    p.add_argument("--net", action="append", default=None, metavar="PATH",
                   help="a SUMO .net.xml to drive instead of the towns (repeatable; nocrash: "
                        "the new town; comparison: instead of the config's unseen maps), demand "
                        "generated for it")
    p.add_argument("--routes-file", dest="routes_files", action="append", default=None,
                   metavar="PATH", help="your own SUMO demand file (.rou.xml: vehicles, trips, "
                   "flows, persons) instead of the generated background demand, on every network "
                   "driven (repeatable; leaderboard and conditions suites; density label "
                   "'routes-file')")
    p.add_argument("--density", default=None,
                   help="one density instead of the suite's (empty, regular, dense)")
    p.add_argument("--condition", dest="conditions", action="append", default=None,
                   metavar="NAME", help="conditions to drive (leaderboard, conditions suites; "
                                        "repeatable; default: the suite's)")
    p.add_argument("--routes", type=int_range(1, 100000), default=None,
                   help="routes per cell and seed (default: config/evaluation.yaml)")
    p.add_argument("--seeds", type=int_range(1, 100), default=None,
                   help="evaluation seeds (default: config, 5)")
    p.add_argument("--seed", type=seed_int, default=0, help="base episode seed (default 0)")
    p.add_argument("--workers", type=int_range(1, 256), default=None,
                   help="worker processes (Ray: actors), one SUMO each, 1..256 (default: "
                        "config, 2; Ray: one per CPU of the cluster)")
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default runs/evaluate/<suite>); reused to resume")
    p.add_argument("--config", type=Path, default=None,
                   help="evaluation.yaml overrides (default: config/evaluation.yaml)")
    p.add_argument("--world-config", type=Path, default=None,
                   help="world.yaml overrides (default: config/world.yaml)")
    add_json_flag(p)
    add_quiet_flag(p)
    p.set_defaults(func=run)


def resolve_agents(names: list[str], checkpoint: Path | None) -> list[tuple[str, str, str]]:
    """(label, registry name, checkpoint) per agent; a user checkpoint's label carries its hash."""
    names = list(dict.fromkeys(names))
    for n in names if checkpoint is None else []:  # a missing shipped model: before anything
        if n in SHIPPED_POLICIES and not policy_path(n).is_file():
            raise InputError(f"the shipped model {n!r} is not installed ({policy_path(n)} does "
                             f"not exist); give --checkpoint PATH or train it (docs/policy.md)")
    if checkpoint is None:
        return [(n, n, "") for n in names]
    learned = [n for n in names if n in POLICY_AGENTS]
    if len(learned) != 1:
        raise InputError(f"--checkpoint {checkpoint} needs exactly one learned agent among "
                         f"--agent ({', '.join(POLICY_AGENTS)}), got {len(learned)}")
    tag = checkpoint_tag(checkpoint)
    return [(f"{n}@{tag}", n, str(checkpoint.resolve())) if n in POLICY_AGENTS else (n, n, "")
            for n in names]


def run(args) -> int:
    # deferred: the runner loads the world, the conditions and the metrics (numpy, shapely,
    # SUMO's tools), which `gp3 --help` (it imports every subcommand module) must not wait for
    from gp3_ros.evaluation.runner import RunSettings, run_jobs
    from gp3_ros.evaluation.summary import summarize
    from gp3_ros.world.demand import density_names
    from gp3_ros.world.towns import TOWN_NAMES, town_from_net
    from gp3_ros.world.user_demand import USER_DEMAND_LABEL
    from gp3_ros.world.world import load_world_config

    set_quiet(args.quiet)
    cfg = load_evaluation_config(args.config)
    load_world_config(args.world_config)  # a bad world.yaml fails before anything runs
    agents = resolve_agents(args.agents or ["autopilot"], args.checkpoint)
    if args.density is not None and args.density not in density_names():
        raise InputError(f"--density {args.density!r} is not known "
                         f"(known: {', '.join(density_names())})")
    for t in args.towns or []:
        if t not in TOWN_NAMES:
            raise InputError(f"--towns: unknown town {t!r} (known: {', '.join(TOWN_NAMES)})")
    for name in args.conditions or []:
        if name not in cfg.condition_set:
            raise InputError(f"--condition {name!r} is not known "
                             f"(known: {', '.join(cfg.condition_set)})")
    if args.conditions and args.suite == "nocrash":
        raise InputError("--condition: the nocrash suite drives its training and new condition "
                         "groups (see config/evaluation.yaml)")
    if args.ray_address is not None and args.backend != "ray":
        raise InputError(f"--ray-address {args.ray_address!r} needs --backend ray")
    if args.backend == "ray":
        from gp3_ros.training.ray_backend import check_ray_address  # deferred: numpy, gymnasium

        check_ray_address(args.ray_address)  # before anything is built
    labels = [a[0] for a in agents]
    reference = args.reference
    if reference is None and args.suite == "comparison" and len(labels) > 1:
        reference = next((lb for lb in labels if lb.split("@", 1)[0] == cfg.comparison.reference),
                         None)
    if reference is not None and reference not in labels:
        match = [lb for lb in labels if lb.split("@", 1)[0] == reference]
        if len(match) != 1:
            raise InputError(f"--reference {reference!r} is not one of the agents driven "
                             f"({', '.join(labels)})")
        reference = match[0]
    venues = [Venue(t) for t in args.towns] if args.towns else None
    nets = None
    if args.net and args.suite == "comparison":
        nets = [Venue(town_from_net(n).name, str(Path(n).resolve())) for n in args.net]
    elif args.net:
        nets = [Venue(town_from_net(n).name, str(Path(n).resolve())) for n in args.net]
        if args.suite == "nocrash":
            train = venues[0] if venues else Venue(cfg.nocrash.train_town)
            if len(nets) != 1:
                raise InputError(f"--net: the nocrash suite takes one new network, not "
                                 f"{len(nets)}")
            venues = [train, nets[0]]
        else:
            venues = (venues or []) + nets
    route_files: tuple = ()
    density = args.density
    if args.routes_files:
        route_files = check_routes_files(args, cfg, venues)
        density = USER_DEMAND_LABEL
    jobs = build_jobs(args.suite, cfg, agents, base_seed=args.seed, towns=venues,
                      routes=args.routes, seeds=args.seeds, density=density,
                      conditions=args.conditions, nets=nets)
    out_dir = args.out or Path("runs") / "evaluate" / args.suite
    settings = RunSettings.load(out_dir.resolve(), args.world_config, args.config,
                                list(dict.fromkeys(j.condition for j in jobs)), route_files,
                                model_hashes(agents))
    workers = args.workers or (None if args.backend == "ray" else cfg.workers)
    log(f"evaluate {args.suite}: {len(jobs)} routes ({', '.join(labels)}), results in "
        f"{out_dir}, " + (f"{workers} worker(s)" if args.backend == "local" else
                          f"Ray {args.ray_address or 'local instance'}, "
                          f"{workers or 'one per CPU'} actor(s)"))

    display = _Progress(len(jobs), args.suite, progress_enabled(), lines=not args.quiet)
    t0 = time.perf_counter()
    execute = None
    if args.backend == "ray":
        from gp3_ros.evaluation.ray_runner import ray_executor  # deferred: imports ray

        execute = ray_executor(args.ray_address)
    outcome = run_jobs(jobs, settings, workers=workers, on_result=display.update,
                       execute=execute)
    display.close()
    summary = summarize(args.suite, jobs, outcome.results, cfg.condition_set,
                        reference=reference, backend=args.backend,
                        results_dir=str(out_dir), interrupted=outcome.interrupted,
                        routes_reused=outcome.reused, routes_driven=outcome.driven,
                        failed=outcome.failed, wall_s=round(time.perf_counter() - t0, 1),
                        models=settings.model_hashes,
                        **({"route_files": list(settings.route_files),
                            "route_files_hash": settings.route_files_hash}
                           if settings.route_files else {}))
    write_json_atomic(out_dir / "summary.json", summary, indent=1, sort_keys=True)
    log(format_cells(summary))
    if "paired" in summary:
        log(format_paired(summary["paired"]))
    if args.json:
        emit_json(summary)
    if outcome.interrupted:
        raise KeyboardInterrupt
    return 1 if outcome.failed else 0


def model_hashes(agents: list[tuple[str, str, str]]) -> dict[str, str]:
    """Label -> content hash of the policy file of every learned agent (its checkpoint or its
    shipped model): results of another model are never reused."""
    return {label: checkpoint_tag(ckpt or policy_path(name)) for label, name, ckpt in agents
            if name in POLICY_AGENTS}


def check_routes_files(args, cfg, venues) -> tuple:
    """The ``--routes-file`` paths, checked against every network the suite drives (a one-line
    InputError naming the file and the value otherwise)."""
    from gp3_ros.world.towns import get_town  # deferred, as in run
    from gp3_ros.world.user_demand import check_route_files

    if args.suite == "nocrash":
        raise InputError("--routes-file: the nocrash suite compares its own densities; use "
                         "the leaderboard or conditions suite with a demand file")
    if args.density is not None:
        raise InputError(f"--density {args.density!r} and --routes-file exclude each other "
                         f"(the file is the demand)")
    if args.suite == "comparison":
        raise InputError("--routes-file: the comparison suite drives its own densities; use "
                         "the leaderboard or conditions suite with a demand file")
    if venues is None:
        names = (cfg.leaderboard.towns or _all_towns()) if args.suite == "leaderboard" \
            else cfg.conditions.towns
        venues_nets = [get_town(t).net_path for t in names]
    else:
        venues_nets = [v.net or get_town(v.town).net_path for v in venues]
    files: tuple = ()
    for net in venues_nets:
        files = check_route_files(args.routes_files, net)
    return files


def _all_towns() -> list[str]:
    from gp3_ros.world.towns import TOWN_NAMES  # deferred, as in run

    return list(TOWN_NAMES)


class _Progress:
    """Routes done, running success rate and time left: a bar on a terminal; off a terminal
    (unless --quiet) a log line at every tenth of the run."""

    def __init__(self, total: int, suite: str, bar: bool, lines: bool) -> None:
        self.total, self.t0, self.n, self.succ = total, time.perf_counter(), 0, 0
        self.started = False
        self.every = max(1, total // 10)
        self.lines = lines and not bar
        self.bar = None
        if bar:
            self.bar = progress_bar(total, f"evaluate {suite}", unit="route")

    def update(self, result: dict, outcome) -> None:
        if not self.started:  # routes found in the folder count as done
            self.started = True
            self.n = outcome.reused
            if self.bar is not None:
                self.bar.update(outcome.reused)
        self.n += 1
        self.succ += bool(result["metrics"]["success"])
        sr = self.succ / max(1, outcome.driven)
        left = (time.perf_counter() - self.t0) / max(1, outcome.driven) * (self.total - self.n)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix_str(f"SR {sr:.2f}")
        elif self.lines and (self.n % self.every == 0 or self.n == self.total):
            log(f"evaluate: {self.n}/{self.total} routes, SR {sr:.2f} (this run), "
                f"{left / 60:.1f} min left")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def format_cells(summary: dict) -> str:
    """One line per cell for humans (stderr)."""
    keys = CELL_KEYS[summary["suite"]]
    lines = [f"{summary['suite']}: {summary['n_routes_done']}/{summary['n_routes']} routes"
             + (" (interrupted)" if summary.get("interrupted") else "")]
    for c in summary["cells"]:
        a, s = c["aggregate"], c["std"]
        lines.append("  " + " ".join(str(c[k]) for k in keys if c[k] != "")
                     + f": SR {100 * a['success_rate']:.1f} +- {100 * s['success_rate']:.1f} %"
                     + f"  DS {a['driving_score']:.3f} +- {s['driving_score']:.3f}"
                     + f"  ({c['n_routes']} routes, {c['n_seeds']} seeds)")
    return "\n".join(lines)


def format_paired(paired: dict) -> str:
    """The paired comparison for humans (stderr): per agent, the mean difference to the
    reference of SR and DS over the routes both drove, +- its standard error, and the ratio."""
    lines = [f"paired against {paired['reference']} (mean difference over the same routes "
             f"+- standard error, difference / SE):"]
    for agent, p in paired["agents"].items():
        parts = []
        for m, label, scale in (("success", "SR", 100.0), ("driving_score", "DS", 1.0)):
            d = p[m]
            se = f"{scale * d['se']:.3g}" if d["se"] is not None else "-"
            z = f"{d['diff_over_se']:+.2f}" if d["diff_over_se"] is not None else "-"
            parts.append(f"{label} {scale * d['mean_diff']:+.3g} +- {se} ({z} SE)")
        lines.append(f"  {agent}: {p['n_pairs']} routes, " + ", ".join(parts))
    return "\n".join(lines)
