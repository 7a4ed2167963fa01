"""The simulator bridge's logic, without DDS: the start-up handshake, stepping, the episode loop.

``sim_bridge_node`` converts and calls: its matches and the graph counts go to
:class:`StartupGate`, commands to :meth:`BridgeLoop.on_command`, its timers to
:meth:`BridgeLoop.realtime_tick` / :meth:`BridgeLoop.overdue`; :class:`BridgeLoop` calls back
``publish(state, step, episode, ns)`` for every new world state and ``route_ended(record,
metrics, ns)`` for every finished route. Lockstep (default) advances the world when the command
stamped with the current step arrives; realtime advances on the wall clock with the latest
command (a safe stop until one has come) and counts the steps whose own command had not come in
time (deadline misses). Episodes run back to back on the one episode loop
(:class:`~gp3_ros.core.episodes.EpisodeLoop`; episode k uses seed + k); stamps continue across
episodes so that they only grow.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import numpy as np

from gp3_ros.core.episodes import EpisodeLoop
from gp3_ros.core.files import write_json_atomic
from gp3_ros.nodes.contract import STEP_NS, STOP_ACTION, time_to_ns


class StartupGate:
    """Start the world only when the whole stack is up: the bridge's publishers have matched
    their awaited subscriptions (``matched``: topic -> count), every awaited topic of the others
    has its count of publishers in the graph, and both have held for ``settle_s`` (so that the
    subscriptions' side of every match completes too); give up after ``timeout_s``."""

    def __init__(self, matched: dict[str, int], publishers: dict[str, int], settle_s: float,
                 timeout_s: float, now: float):
        self.matched, self.publishers = dict(matched), dict(publishers)
        self.settle_s, self.timeout_s = float(settle_s), float(timeout_s)
        self.started = now
        self._ready_at: float | None = None

    def check(self, unmatched: Callable[[dict[str, int]], dict[str, str]],
              count_publishers: Callable[[str], int], now: float) -> str:
        """``"go"``, ``"wait"`` or ``"timeout"``. ``unmatched(wanted)``: the bridge's publishers
        short of their matches (:meth:`gp3_ros.nodes.common.Gp3Node.unmatched`)."""
        ready = (not unmatched(self.matched)
                 and all(count_publishers(t) >= n for t, n in self.publishers.items()))
        if not ready:
            self._ready_at = None
            return "timeout" if now - self.started > self.timeout_s else "wait"
        if self._ready_at is None:
            self._ready_at = now
        return "go" if now - self._ready_at >= self.settle_s else "wait"

    def missing(self, unmatched, count_publishers) -> dict[str, str]:
        out = dict(unmatched(self.matched))
        out.update({t: f"{count_publishers(t)}/{n} publishers"
                    for t, n in self.publishers.items() if count_publishers(t) < n})
        return out


class BridgeLoop:
    """Steps ``world`` (a :class:`~gp3_ros.world.world.DrivingWorld`) through an
    :class:`~gp3_ros.core.episodes.EpisodeLoop` with the planner's commands and keeps
    ``builder``'s past frames in step; see the module docstring. ``params``: the bridge's
    :class:`~gp3_ros.nodes.settings.BridgeConfig`."""

    def __init__(self, world, builder, params, town_name: str,
                 publish: Callable[[Any, int, int, int], None],
                 route_ended: Callable[[dict, dict, int], None] = lambda rec, m, ns: None,
                 clock: Callable[[], float] = time.monotonic, sim_clock=None):
        self.world, self.builder, self.params = world, builder, params
        self.episodes = EpisodeLoop(world)
        self.town_name = town_name
        self._publish_cb, self._route_ended_cb = publish, route_ended
        self._clock = clock
        self.sim_clock = sim_clock  # a SimClockWriter (the launcher reads it) or None
        self.records: list = []
        self.latencies_ms: list[float] = []
        self.commands = 0  # steps whose own command arrived
        self.deadline_misses = 0  # realtime: steps advanced without their own command
        self.steps_total = 0
        self.done = False
        self._offset_ns = 0  # added to world time: stamps continue across episodes
        self._last_ns = -STEP_NS
        self._waiting_ns: int | None = None
        self._sent_at = 0.0
        self._latest: np.ndarray | None = None

    # ------------------------------------------------------------------ episodes
    @property
    def episode(self) -> int:
        """0-based index of the current episode (-1 before :meth:`start`)."""
        return self.episodes.episodes - 1

    def start(self) -> None:
        self._new_episode()

    def _new_episode(self) -> None:
        state = self.episodes.reset(self.params.seed + self.episodes.episodes).state
        self._offset_ns = self._last_ns + STEP_NS - time_to_ns(state.time)
        self.builder.reset()
        self.builder.update(state)
        self._publish(state, 0)

    def _publish(self, state, step: int) -> None:
        ns = time_to_ns(state.time) + self._offset_ns
        self._last_ns = ns
        self._waiting_ns = ns
        self._sent_at = self._clock()
        if self.sim_clock is not None:
            self.sim_clock.write(ns, self.steps_total)
        self._publish_cb(state, step, self.episode, ns)

    @property
    def waiting_ns(self) -> int | None:
        """Stamp of the step whose command has not come yet (None: it came)."""
        return self._waiting_ns

    # ------------------------------------------------------------------ commands
    def on_command(self, action: np.ndarray, ns: int) -> None:
        if self.done:
            return
        if self.params.mode == "realtime":
            self._latest = action
            if ns == self._waiting_ns:
                self._took_command()
            return
        if ns != self._waiting_ns:
            return  # a command for another step (late, repeated): lockstep waits for its own
        self._took_command()
        self.advance(action)

    def _took_command(self) -> None:
        self.latencies_ms.append((self._clock() - self._sent_at) * 1e3)
        self.commands += 1
        self._waiting_ns = None

    def realtime_tick(self) -> None:
        if self.done:
            return
        if self._waiting_ns is not None:
            self.deadline_misses += 1
        self.advance(self._latest if self._latest is not None else STOP_ACTION)

    def overdue(self) -> bool:
        """Lockstep: the awaited command has not come within ``command_timeout_s``."""
        return (self._waiting_ns is not None
                and self._clock() - self._sent_at > self.params.command_timeout_s)

    # ------------------------------------------------------------------ step
    def advance(self, action: np.ndarray) -> None:
        if self.done:
            return
        ev = self.episodes.step(np.asarray(action, np.float64))
        self.steps_total += 1
        self.builder.update(ev.state)
        for rl in ev.routes:
            self._route_ended(rl, time_to_ns(ev.state.time) + self._offset_ns)
        p = self.params
        if (p.routes and len(self.records) >= p.routes) or \
                (p.max_steps and self.steps_total >= p.max_steps):
            self.done = True
            self.write_routes()
            return
        if ev.done:
            self._last_ns = time_to_ns(ev.state.time) + self._offset_ns
            self._new_episode()
        else:
            self._publish(ev.state, ev.step)

    def _route_ended(self, route_log, ns: int) -> None:
        # networkx (via gp3_ros.metrics): loaded on first use, not at import
        from gp3_ros.metrics.driving import route_metrics

        if self.params.routes and len(self.records) >= self.params.routes:
            return
        rec = route_log.to_record(self.town_name)
        self.records.append(rec)
        self._route_ended_cb(rec.to_dict(), route_metrics(rec), ns)
        self.write_routes()

    def summary(self) -> dict:
        p = self.params
        return {"town": self.town_name, "density": p.density, "seed": p.seed, "mode": p.mode,
                "steps": self.steps_total, "commands": self.commands,
                "deadline_misses": self.deadline_misses,
                "routes": [r.to_dict() for r in self.records], "latency_ms": self.latencies_ms}

    def write_routes(self) -> None:
        if self.params.routes_out:
            write_json_atomic(self.params.routes_out, self.summary(), indent=None)
