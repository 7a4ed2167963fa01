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


def progress(iterable: Iterable[T], desc: str, total: int | None = None,
             disable: bool = False) -> Iterable[T]:
    """A tqdm progress bar on stderr; a plain pass-through off a terminal or with ``--quiet``."""
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, file=sys.stderr,
                disable=disable or not progress_enabled(), dynamic_ncols=True, leave=False)
