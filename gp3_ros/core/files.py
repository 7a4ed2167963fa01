"""The one atomic write of the project: a temp file in the target's directory, then ``os.replace``.

A reader (or a process that dies mid-write) sees the old file or the new one, never half of one.
The new file gets the mode a plain ``open(path, "w")`` would give (``mkstemp`` makes 0600 files),
so what the project writes is readable like any other output. :func:`write_atomic` takes the
content; :func:`atomic_path` is the same mechanism for a writer that needs a file name and writes
over time (``cv2.VideoWriter``) or that fills a whole directory (a trajectory log episode).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO, Callable, Iterator


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def default_file_mode() -> int:
    """``0o666`` less the process umask: the mode ``open(path, "w")`` gives a new file."""
    return 0o666 & ~_umask()


def default_dir_mode() -> int:
    """``0o777`` less the process umask: the mode ``mkdir`` gives a new directory."""
    return 0o777 & ~_umask()


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path, mode: int | None = None,
                directory: bool = False) -> Iterator[Path]:
    """A temp path beside ``path`` to write to; when the block ends without an error, it
    becomes ``path`` at once (the old one, if any, replaced); on an error it is removed and the
    old ``path`` is left as it was.

    ``directory=False``: an empty temp file whose name ends like ``path`` (a writer that picks
    its format by the extension, as ``cv2.VideoWriter`` does, sees the target's); ``True``: an
    empty temp directory, filled by the block. The result is synced to disk and gets ``mode``
    (default: what ``open`` / ``mkdir`` would give). The parent directory is created."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    prefix, suffix = f".{path.name}.", ".tmp" + ("" if directory else path.suffix)
    if directory:
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=prefix, suffix=suffix))
    else:
        fd, name = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=suffix)
        os.close(fd)
        tmp = Path(name)
    try:
        yield tmp
        if directory:
            for f in tmp.iterdir():
                if f.is_file():
                    _fsync(f)
            os.chmod(tmp, default_dir_mode() if mode is None else mode)
            _replace_dir(tmp, path)
        else:
            _fsync(tmp)
            os.chmod(tmp, default_file_mode() if mode is None else mode)
            os.replace(tmp, path)
    except BaseException:
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        elif os.path.lexists(tmp):
            os.unlink(tmp)
        raise


def _replace_dir(tmp: Path, path: Path) -> None:
    """``tmp`` becomes ``path``; an old directory there is moved aside first, then removed
    (``rename`` cannot replace a directory that holds files)."""
    if not path.exists():
        os.rename(tmp, path)
        return
    old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".old"))
    os.rename(path, old / path.name)
    try:
        os.rename(tmp, path)
    except BaseException:
        os.rename(old / path.name, path)  # put the old one back
        raise
    finally:
        shutil.rmtree(old, ignore_errors=True)


def write_atomic(path: str | Path, data: bytes | str | Callable[[BinaryIO], Any],
                 mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`) and return the path.

    ``data``: bytes, text (UTF-8), or a callable that writes into the open binary temp file (for
    writers such as ``torch.save``, ``np.savez`` or ``cv2.imencode`` output). ``mode`` defaults to
    :func:`default_file_mode`. The parent directory is created. On any error, the temp file is
    removed and the old ``path`` (if any) is left as it was."""
    path = Path(path)
    with atomic_path(path, mode) as tmp, open(tmp, "wb") as f:
        if callable(data):
            data(f)
        else:
            f.write(data.encode() if isinstance(data, str) else data)
    return path


def write_json_atomic(path: str | Path, obj: Any, indent: int | None = 1,
                      sort_keys: bool = True) -> Path:
    """``obj`` as JSON (one trailing newline) to ``path``, atomically."""
    return write_atomic(path, json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n")
