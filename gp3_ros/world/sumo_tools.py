"""SUMO's command-line tools and the build-once cache, shared by the town builder and the demand
generators: one way to run ``netgenerate`` / ``netconvert`` / ``randomTrips.py`` / ``sumo`` as a
subprocess (:func:`run_tool`: a one-line error naming the step, never a traceback) and one way to
build a cache directory exactly once across processes (:func:`build_once`: built in a temporary
directory next to it and renamed into place under a file lock, so no process sees half of it).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Callable, Iterator

from gp3_ros.core.errors import Gp3Error, InputError
from gp3_ros.core.files import atomic_path


def sumo_home() -> Path:
    import sumo  # the eclipse-sumo wheel: imported when a tool is first needed

    return Path(sumo.SUMO_HOME)


def sumo_version() -> str:
    for dist in ("eclipse-sumo", "sumolib"):
        try:
            return metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return "unknown"


def sumo_env() -> dict[str, str]:
    """The environment for a SUMO tool: this process's, with ``SUMO_HOME`` set."""
    env = dict(os.environ)
    env["SUMO_HOME"] = str(sumo_home())
    return env


_sumo_env = sumo_env  # the name the modules used before the split


def first_error_line(text: str) -> str:
    """The line of a tool's output that says what went wrong: the first one mentioning an error
    (SUMO's ``Error: ...``, a Python ``...Error: ...``), else the last line."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return next((ln for ln in lines if "rror" in ln), lines[-1] if lines else "no output")


#: Part of the message of a tool that ran past its time limit (callers tell it from a failure).
TIMED_OUT = "ran longer than"


def run_tool(args: list[str], cwd: Path, what: str, timeout_s: float,
             error: type[Gp3Error] = InputError) -> None:
    """Run one tool; a failure or a time-out raises ``error`` (one line: ``what``, the tool and
    its first error line). Towns raise ``ConfigError`` (a recipe is config), demand ``InputError``.
    The tool runs in its own process group, so a time-out (or Ctrl-C) also ends what it started
    (randomTrips.py runs duarouter): nothing is left running."""
    tool = Path(args[0]).name if not args[0].endswith("python") else Path(args[1]).name
    proc = subprocess.Popen(args, cwd=cwd, env=sumo_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        _kill_group(proc)
        raise error(f"{what}: {tool} {TIMED_OUT} {timeout_s} s") from None
    except BaseException:
        _kill_group(proc)
        raise
    if proc.returncode != 0:
        raise error(f"{what}: {tool} failed: {first_error_line(err + out)}")


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.communicate()


@contextlib.contextmanager
def file_lock(path: Path) -> Iterator[None]:
    """An exclusive advisory lock (fcntl) held for the ``with`` block, across processes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def build_once(final: Path, complete: Callable[[Path], bool],
               build: Callable[[Path], None]) -> Path:
    """Make sure the cache directory ``final`` is complete (``complete(final)``), building it at
    most once across processes: ``build(tmp)`` fills a fresh temporary directory beside it, which
    is then renamed to ``final`` under a lock (``.<name>.lock`` beside it). A failed build leaves
    nothing behind; a stale, incomplete ``final`` is replaced."""
    if complete(final):
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    with file_lock(final.parent / f".{final.name}.lock"):
        if complete(final):  # another process built it meanwhile
            return final
        with atomic_path(final, directory=True) as tmp:  # the project's one atomic write
            build(tmp)
    return final
