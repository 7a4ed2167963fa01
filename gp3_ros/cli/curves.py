"""``gp3 curves``: learning curves of ``gp3 train`` runs as one PNG (runs overlaid).

``gp3 curves --run gp3=runs/gp3 --run no-prediction=runs/gp3_none --out docs/img/curves.png``
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gp3_ros.cli.common import log, positive_int
from gp3_ros.core.errors import InputError


def register(sub) -> None:
    p = sub.add_parser("curves", help="learning curves of training runs (PNG)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run", action="append", required=True, metavar="LABEL=RUN_DIR",
                   help="a run directory of gp3 train, with its legend label (repeatable)")
    p.add_argument("--out", type=Path, required=True, help="PNG to write")
    p.add_argument("--smooth", type=positive_int, default=3,
                   help="moving average over this many updates (default 3)")
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy imports stay inside run: `gp3 --help` imports every subcommand module
    from gp3_ros.training.curves import plot_runs

    runs = {}
    for item in args.run:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise InputError(f"--run {item!r} must be LABEL=RUN_DIR")
        runs[label] = path
    out = plot_runs(runs, args.out, args.smooth)
    log(f"curves: wrote {out}")
    return 0
