"""Logs and progress bars on stderr, shared by the core and the command line.

stdout is reserved for the one JSON object of ``--json``; everything a person reads goes to
stderr. Progress bars are drawn only on a terminal and never with ``--quiet`` (or
``GP3_QUIET=1``).
"""

from __future__ import annotations

import os
import sys
from typing import Any, Iterable, TypeVar

T = TypeVar("T")
_QUIET = {"on": os.environ.get("GP3_QUIET", "") not in ("", "0")}


def log(*parts: Any) -> None:
    print(*parts, file=sys.stderr, flush=True)


def set_quiet(quiet: bool) -> None:
    """Silence every progress bar of this process (``--quiet``; also env ``GP3_QUIET=1``)."""
    _QUIET["on"] = bool(quiet)


def progress_enabled() -> bool:
    """Progress bars are drawn only on a terminal, and never with ``--quiet``."""
    return not _QUIET["on"] and sys.stderr.isatty()


def progress_bar(total: int | None, desc: str, unit: str = "it", disable: bool = False,
                 leave: bool = False, smoothing: float = 0.3, iterable: Iterable | None = None):
    """The one progress bar: tqdm on stderr, drawn only where :func:`progress_enabled` says (a
    terminal, no ``--quiet``) and ``disable`` is false; otherwise tqdm's own no-op bar (its
    ``update`` / ``set_postfix_str`` / ``close`` still work). For loops that count their own
    steps (``bar.update(n)``, the trainer's); :func:`progress` wraps an iterable."""
    from tqdm import tqdm  # deferred: `gp3 --help` imports this module

    return tqdm(iterable, desc=desc, total=total, unit=unit, file=sys.stderr,
                disable=disable or not progress_enabled(), dynamic_ncols=True, leave=leave,
                smoothing=smoothing)


def progress(iterable: Iterable[T], desc: str, total: int | None = None,
             disable: bool = False) -> Iterable[T]:
    """:func:`progress_bar` over ``iterable``; a plain pass-through off a terminal or with
    ``--quiet``."""
    return progress_bar(total, desc, disable=disable, iterable=iterable)
