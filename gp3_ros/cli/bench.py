"""``gp3 bench <name>``: speed/quality benchmarks; each lives in ``gp3_ros.benchmarks.<name>``.

A benchmark module defines ``register(subparsers)`` like a subcommand. ``--json`` prints the figures;
``--report PATH`` also writes them to a JSON file.
"""

from __future__ import annotations

import importlib

BENCHMARKS = ["env", "observation", "predictor", "train", "stack"]


def register(sub) -> None:
    parser = sub.add_parser("bench", help="speed and quality benchmarks",
                            description="Speed and quality benchmarks. They report, never assert.")
    bench_sub = parser.add_subparsers(dest="benchmark", metavar="<benchmark>", required=True)
    for name in BENCHMARKS:
        try:
            module = importlib.import_module(f"gp3_ros.benchmarks.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"gp3_ros.benchmarks.{name}":
                continue
            raise
        module.register(bench_sub)
