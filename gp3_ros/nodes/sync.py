"""Matching messages of one step by their stamp (pure Python, no rclpy).

:class:`StampSync` collects keyed inputs per stamp; :class:`StepFeed` is the ego state + tracked
objects pair every node downstream of the bridge is fed (the prediction node's and the planner's
track histories, via :func:`feed_histories`).

Every header carries the stamp of the world state it derives from, and stamps only grow during a
run (the bridge continues the clock across episodes), so a step is complete when every input with
its stamp has arrived; older incomplete steps are dropped when a newer one completes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable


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


@dataclass
class StepInputs:
    """The ego state and the tracked objects of one step (what every node downstream of the
    bridge is fed), ``new_episode`` on an episode's first step."""

    ns: int
    ego: Any
    step: int
    episode: int
    vehicles: Any
    pedestrians: Any
    new_episode: bool


class StepFeed:
    """Ego state + objects matched by stamp, handed on once per complete step, in order.

    ``put("ego", ns, (ego, step, episode))`` and ``put("objects", ns, (vehicles, pedestrians))``
    in any order; ``on_step(StepInputs)`` is called when both of a step are there."""

    def __init__(self, on_step: Callable[[StepInputs], None]):
        self.sync = StampSync(["ego", "objects"])
        self.on_step = on_step
        self.episode: int | None = None

    @property
    def last_complete(self) -> int:
        return self.sync.last_complete

    def put(self, key: str, ns: int, value: Any) -> None:
        got = self.sync.put(key, ns, value)
        if got is None:
            return
        ego, step, episode = got["ego"]
        new = step == 0 or episode != self.episode
        self.episode = episode
        self.on_step(StepInputs(ns, ego, step, episode, *got["objects"], new))


def feed_histories(router, s: StepInputs) -> None:
    """Keep a PredictionRouter's track histories in step (reset on a new episode)."""
    if s.new_episode:
        router.reset()
    router.push(s.vehicles, s.pedestrians)
