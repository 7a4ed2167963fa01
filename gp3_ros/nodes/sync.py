"""Matching messages of one step by their stamp (pure Python, no rclpy).

Every header carries the stamp of the world state it derives from, and stamps only grow during a
run (the bridge continues the clock across episodes), so a step is complete when every input with
its stamp has arrived; older incomplete steps are dropped when a newer one completes.
"""

from __future__ import annotations

from typing import Any


class StampSync:
    """Collect ``keys`` per stamp; :meth:`put` returns the complete set once all are there."""

    def __init__(self, keys: list[str], max_pending: int = 64):
        self.keys = list(keys)
        self.max_pending = int(max_pending)
        self._pending: dict[int, dict[str, Any]] = {}
        self.last_complete = -1
        self.dropped = 0  # incomplete steps dropped

    def put(self, key: str, ns: int, value: Any) -> dict[str, Any] | None:
        if ns <= self.last_complete:
            return None  # a late or repeated message of a step already handled
        slot = self._pending.setdefault(ns, {})
        slot[key] = value
        if len(slot) < len(self.keys) or any(k not in slot for k in self.keys):
            if len(self._pending) > self.max_pending:
                oldest = min(self._pending)
                del self._pending[oldest]
                self.dropped += 1
            return None
        return self.complete(ns)

    def complete(self, ns: int) -> dict[str, Any]:
        """Take the inputs of ``ns`` (complete or not) and drop every older step."""
        slot = self._pending.pop(ns, {})
        for old in [s for s in self._pending if s < ns]:
            del self._pending[old]
            self.dropped += 1
        self.last_complete = ns
        return slot

    def pending(self) -> dict[int, dict[str, Any]]:
        return self._pending

    def reset(self) -> None:
        self._pending.clear()
        self.last_complete = -1
