"""The bridge's current stamp in a small file, for the launcher (which has no ROS graph).

The bridge rewrites 24 bytes in place every step (stamp ns, steps driven, and a check word), one
``pwrite``; the launcher reads them to say at which sim time a node exited. A read that races a
write sees a check word that does not match and is retried. Pure Python: no rclpy.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

_FORMAT = struct.Struct("<qqq")
_MAGIC = 0x6770335F636C6B  # "gp3_clk"


class SimClockWriter:
    """Keeps ``(stamp_ns, steps)`` in ``path`` (created, truncated to the record)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)

    def write(self, stamp_ns: int, steps: int) -> None:
        os.pwrite(self._fd, _FORMAT.pack(stamp_ns, steps, stamp_ns ^ steps ^ _MAGIC), 0)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def read_sim_clock(path: str | Path, tries: int = 5) -> tuple[int, int] | None:
    """``(stamp_ns, steps)`` or None when the file is missing or never written."""
    for _ in range(tries):
        try:
            data = Path(path).read_bytes()
        except OSError:
            return None
        if len(data) < _FORMAT.size:
            return None
        ns, steps, check = _FORMAT.unpack_from(data)
        if check == ns ^ steps ^ _MAGIC:
            return ns, steps
    return None
