"""A stop request that never interrupts a write: SIGINT / SIGTERM set a flag, the loop acts.

Python's SIGINT handler raises KeyboardInterrupt in whatever code runs in the main thread at that
moment; in a recorder that was a subscription callback halfway through a flush (issue 24: the
chunk index was kept, the chunk was not written, and ``close`` then put the metadata record where
the chunk belonged). With :class:`StopRequest` installed, the signal only records that a stop was
asked for; the recorder's loop (a spin loop's timer, a test's write loop) sees
:attr:`StopRequest.requested` between two messages and closes the recording there.
"""

from __future__ import annotations

import signal
from typing import Callable


class StopRequest:
    def __init__(self, signals=(signal.SIGINT, signal.SIGTERM),
                 on_request: Callable[[int], None] | None = None):
        self.signum: int | None = None
        self._on_request = on_request
        self._previous = {s: signal.signal(s, self._handle) for s in signals}

    def _handle(self, signum, frame) -> None:
        first = self.signum is None
        self.signum = signum
        if first and self._on_request is not None:
            self._on_request(signum)

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def restore(self) -> None:
        """Put back the handlers Python had (one installed from C, such as rclpy's, reads as
        None and cannot be put back: that signal goes to its default)."""
        for s, h in self._previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)
