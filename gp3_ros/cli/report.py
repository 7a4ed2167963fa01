"""``gp3 report RESULTS...``: the evaluation results as the paper's tables and bar plots.

RESULTS are ``gp3 evaluate --out`` folders (or their ``--json`` outputs), of any suites; several of
one suite are merged. Writes ``--out DIR/report.md`` (Markdown tables: SR and DS per town per
agent, every metric per town, conditions per town, the NoCrash ablation; each cell with its 95 %
interval over routes, Wilson for success rate) and one PNG per suite (success-rate bars with
those intervals); with ``--reference`` a paired table (per-route differences and their standard
error). Only the agents that ship are shown unless ``--agent`` / ``--all-agents`` say otherwise.
``--json`` prints the paths and the recomputed cells.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gp3_ros.cli.common import add_json_flag, emit_json, log
from gp3_ros.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("report", help="Markdown tables and plots from evaluation results",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results", nargs="+", type=Path, metavar="RESULTS",
                   help="gp3 evaluate results folders or summary JSON files")
    p.add_argument("--out", type=Path, default=Path("reports/evaluation"),
                   help="folder for report.md and the PNGs (default reports/evaluation)")
    p.add_argument("--title", default="Evaluation results", help="the report's heading")
    p.add_argument("--agent", dest="agents", action="append", default=None, metavar="AGENT",
                   help="an agent to show (repeatable; default: the agents that ship, "
                        "models/policy/*.pt + follower + autopilot)")
    p.add_argument("--all-agents", action="store_true",
                   help="show every agent in the results (user checkpoints, random, ...)")
    p.add_argument("--reference", default=None, metavar="AGENT",
                   help="compare every agent with this one route by route (default: the "
                        "reference each evaluation was run with)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy imports stay inside run: `gp3 --help` imports every subcommand module
    from gp3_ros.evaluation.report import write_report

    if args.all_agents and args.agents:
        raise InputError("--all-agents and --agent exclude each other")
    agents = ["*"] if args.all_agents else args.agents
    out = write_report(args.results, args.out, args.title, agents=agents,
                       reference=args.reference)
    log(f"report: {out['report']} ({', '.join(Path(f).name for f in out['figures'])})")
    if args.json:
        emit_json(out)
    return 0
