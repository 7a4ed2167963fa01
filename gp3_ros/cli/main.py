"""``gp3``: entry point. Subcommand modules are listed in ``SUBCOMMANDS``.

Each module defines ``register(subparsers)`` which adds its parser and sets ``func`` to a
``run(args) -> int``. Modules import heavy dependencies (torch, libsumo) inside ``run`` so that
``gp3 --help`` stays fast. A :class:`~gp3_ros.core.errors.Gp3Error` becomes a one-line message on
stderr and exit code 2; Ctrl-C or SIGTERM exits 130 after the command has saved what it had.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys

from gp3_ros import __version__
from gp3_ros.cli.common import Gp3ArgumentParser
from gp3_ros.core.errors import Gp3Error

# Module names under gp3_ros.cli, in help order.
SUBCOMMANDS = [
    "towns",
    "drive",
    "evaluate",
    "report",
    "stack",
    "bag",
    "render",
    "collect",
    "train_predictor",
    "eval_predictor",
    "fit_blend",
    "train",
    "curves",
    "bench",
]


def build_parser() -> argparse.ArgumentParser:
    parser = Gp3ArgumentParser(  # one-line errors; subcommand parsers inherit the class
        prog="gp3", description="GP3Net planner on SUMO: towns, driving, observation, prediction.")
    parser.add_argument("--version", action="version", version=f"gp3 {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="<command>")
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"gp3_ros.cli.{name}")
        except ModuleNotFoundError as e:
            if e.name == f"gp3_ros.cli.{name}":
                continue  # subcommand not part of this build
            raise
        module.register(sub)
    return parser


def _terminate(signum, frame):
    """SIGTERM (``kill``, a scheduler, ``timeout``) takes the same path as Ctrl-C, so every
    command saves what it has recorded or trained before it exits."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGTERM, _terminate)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.func(args) or 0)
    except Gp3Error as e:
        print(f"gp3 {args.command}: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print(f"gp3 {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
