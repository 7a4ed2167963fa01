"""Helpers shared by subcommands: JSON output, progress bars, common arguments.

Figures go to stdout as one JSON object with ``--json``; everything else (logs, progress, tables
for humans) goes to stderr, so ``gp3 ... --json | jq`` always works.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Any, Iterable, TypeVar

import numpy as np

T = TypeVar("T")


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return _plain(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def emit_json(obj: dict) -> None:
    """Print one JSON object on stdout (numpy values converted, NaN/inf as null)."""
    sys.stdout.write(json.dumps(_plain(obj), indent=2, sort_keys=False) + "\n")
    sys.stdout.flush()


def log(*parts: Any) -> None:
    print(*parts, file=sys.stderr, flush=True)


def progress(iterable: Iterable[T], desc: str, total: int | None = None,
             disable: bool = False) -> Iterable[T]:
    """A tqdm progress bar on stderr."""
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, file=sys.stderr, disable=disable,
                dynamic_ncols=True, leave=False)


def add_json_flag(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print the figures as one JSON object on stdout")


def add_seed(parser, default: int = 0) -> None:
    parser.add_argument("--seed", type=int, default=default, help=f"random seed (default {default})")
