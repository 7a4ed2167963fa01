"""One node's diagnostic status by the ROS conventions (pure Python, no rclpy).

rqt_robot_monitor and diagnostic_aggregator expect one status per component at about 1 Hz plus
one at each transition. A :class:`StatusReporter` emits:

- a periodic status once per ``period_s`` of the node's time (the stamps of the inputs it handles,
  i.e. sim time; a node without stamped inputs ticks it with its wall clock), with the node's
  state, its counters in the key-values and the input kinds it rejected in that period;
- a status at once when the state changes (:meth:`set_state`: entering the fallback, a safe
  stop, recovery) and for a rejected input with a reason not seen yet in the period (a few a
  period at most); never one per step.

``emit(level, message, ns, values)`` publishes (``Gp3Node`` puts it on ``/diagnostics``).
"""

from __future__ import annotations

from typing import Callable

LEVELS = ("ok", "warn", "error", "stale")
#: statuses at once for rejected inputs in one period (each a reason not seen yet in it)
MAX_REJECT_STATUSES = 8


class StatusReporter:
    def __init__(self, emit: Callable[[str, str, int, dict], None], period_s: float = 1.0,
                 values: Callable[[], dict] = dict):
        self._emit = emit
        self.period_ns = int(round(period_s * 1e9))
        self._values = values
        self.level, self.message = "ok", "running"
        self.ns = 0  # the newest stamp seen
        self._last_periodic: int | None = None
        self.rejected = 0
        self._rejected_now: dict[str, list[str]] = {}  # kind -> its reasons, this period
        self._reject_statuses = 0  # statuses of rejections sent this period
        self.emitted = 0

    # ------------------------------------------------------------------ time
    def tick(self, ns: int) -> None:
        """The node handled an input stamped ``ns``: a periodic status when one is due."""
        ns = int(ns)
        if ns > self.ns:
            self.ns = ns
        if self._last_periodic is None:
            self._last_periodic = self.ns  # the first period starts at the first stamp
            return
        if self.ns - self._last_periodic >= self.period_ns:
            self._last_periodic = self.ns
            self._publish_periodic()

    # ------------------------------------------------------------------ state
    def set_state(self, level: str, message: str, ns: int | None = None, **extra) -> bool:
        """A transition: publish at once when ``(level, message)`` differs from the current
        state; returns whether it did."""
        if level not in LEVELS:
            raise ValueError(f"level {level!r} is not one of {LEVELS}")
        if ns is not None and int(ns) > self.ns:
            self.ns = int(ns)
        if (level, message) == (self.level, self.message):
            return False
        self.level, self.message = level, message
        self._send(level, message, {**self._values(), **extra})
        return True

    def rejected_input(self, kind: str, reason: str) -> bool:
        """A malformed input of ``kind``: counted; a status at once for a reason not seen yet
        in the current period (at most ``MAX_REJECT_STATUSES`` a period, the rest counted)."""
        self.rejected += 1
        seen = self._rejected_now.setdefault(kind, [])
        new = reason not in seen
        if new:
            seen.append(reason)
        if not new or self._reject_statuses >= MAX_REJECT_STATUSES:
            return False
        self._reject_statuses += 1
        self._send("warn", f"rejected {kind}: {reason}",
                   {**self._values(), "rejected": self.rejected})
        return True

    # ------------------------------------------------------------------ out
    def _publish_periodic(self) -> None:
        level, message = self.level, self.message
        if self._rejected_now:
            level = "warn" if level == "ok" else level
            message += "; rejected " + "; ".join(f"{k}: {' / '.join(r)}" for k, r in
                                                  self._rejected_now.items())
            self._rejected_now = {}
        self._reject_statuses = 0
        self._send(level, message, {**self._values(), "rejected": self.rejected})

    def _send(self, level: str, message: str, values: dict) -> None:
        self.emitted += 1
        self._emit(level, message, self.ns, values)
