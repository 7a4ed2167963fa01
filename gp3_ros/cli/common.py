"""Helpers shared by subcommands: JSON output, progress bars, range-checked argument types.

Figures go to stdout as one JSON object with ``--json``; everything else (logs, progress, tables
for humans) goes to stderr, so ``gp3 ... --json | jq`` always works.

Every numeric flag uses one of the argparse types below (:func:`non_negative_int`,
:func:`positive_int`, :func:`seed_int`, :func:`positive_float`, ...): a bad value is rejected while
the command line is parsed, before anything is built or written, with one line naming the flag and
the value (``gp3 drive: error: argument --seed: -5 must be >= 0``) and exit code 2
(:class:`Gp3ArgumentParser`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any, Callable

import numpy as np

from gp3_ros.core.console import log, progress, progress_enabled, set_quiet  # noqa: F401


#: largest accepted seed: SUMO's ``--seed`` is a 32-bit int and episode seeds add offsets to it
MAX_SEED = 2_000_000_000



class Gp3ArgumentParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are ONE line (``gp3 drive: error: ...``) and exit code 2,
    like every other user error of the command line (argparse prints the whole usage first)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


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


def add_json_flag(parser) -> None:
    parser.add_argument("--json", action="store_true",
                        help="print the figures as one JSON object on stdout")


def add_quiet_flag(parser) -> None:
    parser.add_argument("--quiet", action="store_true",
                        help="no progress display (it is drawn only on a terminal anyway)")


# ---------------------------------------------------------------------------- argument types
def _number(kind: type, lo: float | None, hi: float | None, name: str,
            lo_open: bool = False) -> Callable[[str], Any]:
    """An argparse ``type=`` that parses ``kind`` and checks ``lo <= value <= hi`` (``lo <
    value`` with ``lo_open``)."""

    def show(v) -> str:
        return str(v) if kind is int else f"{v:g}"

    def parse(text: str):
        try:
            value = kind(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if kind is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} must be a finite number")
        if lo is not None and lo_open and value <= lo:
            raise argparse.ArgumentTypeError(f"{text} must be > {show(lo)}")
        if lo is not None and value < lo:
            raise argparse.ArgumentTypeError(f"{text} must be >= {show(lo)}")
        if hi is not None and value > hi:
            raise argparse.ArgumentTypeError(f"{text} must be <= {show(hi)}")
        return value

    parse.__name__ = name
    return parse


def int_range(lo: int | None = None, hi: int | None = None) -> Callable[[str], int]:
    """Integers in [lo, hi] (either bound may be None)."""
    return _number(int, lo, hi, f"int[{lo},{hi}]")


def float_range(lo: float | None = None, hi: float | None = None) -> Callable[[str], float]:
    """Finite floats in [lo, hi] (either bound may be None)."""
    return _number(float, lo, hi, f"float[{lo},{hi}]")


non_negative_int = _number(int, 0, None, "non_negative_int")
positive_int = _number(int, 1, None, "positive_int")
seed_int = _number(int, 0, MAX_SEED, "seed_int")
positive_float = _number(float, 0.0, None, "positive_float", lo_open=True)
non_negative_float = _number(float, 0.0, None, "non_negative_float")
fraction = _number(float, 0.0, 1.0, "fraction")


def add_seed(parser, default: int = 0, help: str | None = None) -> None:
    parser.add_argument("--seed", type=seed_int, default=default,
                        help=help or f"random seed, 0..{MAX_SEED} (default {default})")
