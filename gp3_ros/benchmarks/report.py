"""Common output of benchmarks: JSON on stdout and an optional report file."""

from __future__ import annotations

import os
import platform
from pathlib import Path

from gp3_ros.cli.common import _plain, emit_json, log
from gp3_ros.core.files import write_json_atomic


def add_report_args(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the figures as JSON on stdout")
    parser.add_argument("--report", type=Path, default=None,
                        help="also write the figures to this JSON file")


def machine() -> dict:
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count()}


def finish(args, name: str, figures: dict, summary_lines: list[str]) -> int:
    figures = {"benchmark": name, **figures, "machine": machine()}
    if args.json:
        emit_json(figures)
    else:
        for line in summary_lines:
            log(line)
    if args.report:
        write_json_atomic(args.report, _plain(figures), indent=2, sort_keys=False)
    return 0
