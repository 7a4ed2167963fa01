"""The one atomic write of the project: a temp file in the target's directory, then ``os.replace``.

A reader (or a process that dies mid-write) sees the old file or the new one, never half of one.
The new file gets the mode a plain ``open(path, "w")`` would give (``mkstemp`` makes 0600 files),
so what the project writes is readable like any other output.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Callable


def default_file_mode() -> int:
    """``0o666`` less the process umask: the mode ``open(path, "w")`` gives a new file."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def write_atomic(path: str | Path, data: bytes | str | Callable[[BinaryIO], Any],
                 mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` atomically and return the path.

    ``data``: bytes, text (UTF-8), or a callable that writes into the open binary temp file (for
    writers such as ``torch.save``, ``np.savez`` or ``cv2.imencode`` output). ``mode`` defaults to
    :func:`default_file_mode`. The parent directory is created. On any error, the temp file is
    removed and the old ``path`` (if any) is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            if callable(data):
                data(f)
            else:
                f.write(data.encode() if isinstance(data, str) else data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, default_file_mode() if mode is None else mode)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def write_json_atomic(path: str | Path, obj: Any, indent: int | None = 1,
                      sort_keys: bool = True) -> Path:
    """``obj`` as JSON (one trailing newline) to ``path``, atomically."""
    return write_atomic(path, json.dumps(obj, indent=indent, sort_keys=sort_keys) + "\n")
