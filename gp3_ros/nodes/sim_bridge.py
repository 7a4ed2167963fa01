"""sim_bridge_node: owns the SUMO world; publishes every step's state, applies the command.

Per step it publishes ``/clock``, the ego (odometry and the exact ego-state table), the tracked
objects, the stop lines, the route (on change), the O_c + O_p layers (drawn by the same
``ObservationBuilder`` the offline env uses) and, when a route ends, its metrics. Lockstep mode
(default) steps the world when the command stamped with the current step arrives; realtime mode
steps at ``rate_hz`` with the latest command (a safe stop until one has come). Episodes run back
to back (episode k uses seed + k) until ``routes`` routes have ended or ``max_steps`` steps were
driven; stamps continue across episodes so that they only grow.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import Gp3Node, node_main

STEP_NS = 100_000_000


class SimBridgeNode(Gp3Node):
    def __init__(self) -> None:
        super().__init__("sim_bridge_node")
        from gp3_ros.observation.builder import load_observation_config, make_observation_builder
        from gp3_ros.world.towns import resolve_town
        from gp3_ros.world.world import DrivingWorld, load_world_config

        p = self.params
        wcfg = load_world_config(p.world_config or None)
        # Routes are judged one by one (each has its own time limit), as in `gp3 drive`.
        self.world_config = dataclasses.replace(wcfg, max_episode_steps=10 ** 9)
        self.town = resolve_town(None if p.net else p.town, p.net or None)
        self.ocfg = load_observation_config(p.observation_config or None)
        self.world = DrivingWorld(self.world_config, self.town, p.density, p.seed)
        self.builder = make_observation_builder(self.town, self.ocfg)
        self.await_subs = self._parse_await(p.await_subscribers, "await_subscribers")
        self.await_pubs = self._parse_await(p.await_publishers, "await_publishers")
        self._ready_at: float | None = None
        self.pub = {t.name: self.publisher(t) for t in
                    (C.CLOCK, C.ODOMETRY, C.EGO_STATE, C.OBJECTS, C.ROUTE, C.STOP_LINES,
                     C.CONTEXT_PAST, C.ROUTE_METRICS, C.VIZ_OBJECTS)}
        self.subscribe(C.COMMAND, self._on_command)
        self.records: list = []
        self.latencies_ms: list[float] = []
        self.episode = -1
        self.steps_total = 0
        self._offset_ns = 0  # added to world time: stamps continue across episodes
        self._last_ns = -STEP_NS
        self._route_sent: np.ndarray | None = None
        self._waiting_ns: int | None = None
        self._sent_at = 0.0
        self._latest: np.ndarray | None = None
        self._taken = 0
        self._started = time.monotonic()
        self._running = False
        self._startup = self.create_timer(0.05, self._try_start)
        self._timer = None

    @staticmethod
    def _parse_await(entries: list[str], what: str) -> dict[str, int]:
        out = {}
        for e in entries:
            name, sep, count = e.partition("=")
            if not sep or not count.isdigit() or name not in C.BY_NAME:
                raise InputError(f"{what} entry {e!r} must be topic=count with a topic of the "
                                 "contract")
            out[name] = int(count)
        return out

    # ------------------------------------------------------------------ start
    def _try_start(self) -> None:
        ready = (all(self.count_subscribers(t) >= n for t, n in self.await_subs.items())
                 and all(self.count_publishers(t) >= n for t, n in self.await_pubs.items()))
        now = time.monotonic()
        if not ready:
            self._ready_at = None
            if now - self._started > self.params.startup_timeout_s:
                missing = {t: f"{self.count_subscribers(t)}/{n} subscribers"
                           for t, n in self.await_subs.items()}
                missing.update({t: f"{self.count_publishers(t)}/{n} publishers"
                                for t, n in self.await_pubs.items()})
                self.get_logger().error(f"the stack did not come up: {missing}")
                self.finish(1)
            return
        if self._ready_at is None:
            self._ready_at = now
        if now - self._ready_at < self.params.startup_settle_s:
            return
        self._startup.cancel()
        self._running = True
        self._new_episode()
        if self.params.mode == "realtime":
            self._timer = self.create_timer(1.0 / self.params.rate_hz, self._realtime_step)
        else:
            self._timer = self.create_timer(1.0, self._lockstep_watch)

    def _new_episode(self) -> None:
        self.episode += 1
        state = self.world.reset(seed=self.params.seed + self.episode)
        self._offset_ns = self._last_ns + STEP_NS - M.time_to_ns(state.time)
        self._taken = 0
        self.builder.reset()
        self.builder.update(state)
        self._publish(state, 0)

    # ------------------------------------------------------------------ publish
    def _publish(self, state, step: int) -> None:
        ns = M.time_to_ns(state.time) + self._offset_ns
        self._last_ns = ns
        pub = self.pub
        self._waiting_ns = ns
        self._sent_at = time.monotonic()
        # What the prediction node needs goes first, so that it predicts while the layers are
        # drawn here: the objects, then the ego state (on which the nodes downstream complete a
        # step), then the rest.
        pub[C.OBJECTS.name].publish(M.objects_to_msg(state.vehicles, state.pedestrians, ns))
        pub[C.EGO_STATE.name].publish(M.ego_to_msg(state.ego, step, self.episode, ns))
        pub[C.CLOCK.name].publish(M.clock_msg(ns))
        pub[C.CONTEXT_PAST.name].publish(M.layers_to_image(self.builder.context_past_layers(), ns))
        route = np.asarray(state.route_xy, float)
        if self._route_sent is None or not np.array_equal(route, self._route_sent):
            self._route_sent = route.copy()
            pub[C.ROUTE.name].publish(M.route_msg(route, ns))
        pub[C.STOP_LINES.name].publish(M.stop_lines_to_msg(state.lights, state.stop_signs, ns))
        pub[C.ODOMETRY.name].publish(M.odometry_msg(state.ego, ns))
        if self.params.publish_viz:
            pub[C.VIZ_OBJECTS.name].publish(M.object_markers(state.vehicles, state.pedestrians,
                                                             state.ego, ns))

    # ------------------------------------------------------------------ commands
    def _on_command(self, msg) -> None:
        try:
            action, ns = M.command_from_msg(msg)
        except InputError as e:
            self.reject("command", e)
            return
        if not self._running:
            return
        if self.params.mode == "realtime":
            self._latest = action
            if ns == self._waiting_ns:
                self._record_latency()
            return
        if ns != self._waiting_ns:
            return  # a command for another step (late, repeated): lockstep waits for its own
        self._record_latency()
        self._advance(action)

    def _record_latency(self) -> None:
        self.latencies_ms.append((time.monotonic() - self._sent_at) * 1e3)
        self._waiting_ns = None

    def _realtime_step(self) -> None:
        self._advance(self._latest if self._latest is not None else M.STOP_ACTION)

    def _lockstep_watch(self) -> None:
        if self._waiting_ns is not None and \
                time.monotonic() - self._sent_at > self.params.command_timeout_s:
            self.get_logger().error(f"no command for stamp {self._waiting_ns} within "
                                    f"{self.params.command_timeout_s} s: giving up")
            self.finish(1)

    # ------------------------------------------------------------------ step
    def _advance(self, action: np.ndarray) -> None:
        if self.finished.done():
            return
        r = self.world.step(np.asarray(action, np.float64))
        self.steps_total += 1
        self.builder.update(r.state)
        logs = self.world.route_logs
        for rl in logs[self._taken:]:
            self._route_ended(rl, M.time_to_ns(r.state.time) + self._offset_ns)
        self._taken = len(logs)
        p = self.params
        if (p.routes and len(self.records) >= p.routes) or \
                (p.max_steps and self.steps_total >= p.max_steps):
            self._write_routes()
            self.finish(0)
            return
        if r.terminated or r.truncated:
            self._last_ns = M.time_to_ns(r.state.time) + self._offset_ns
            self._new_episode()
        else:
            self._publish(r.state, self.world.steps)

    def _route_ended(self, route_log, ns: int) -> None:
        from gp3_ros.metrics.driving import route_metrics

        if self.params.routes and len(self.records) >= self.params.routes:
            return
        rec = route_log.to_record(self.town.name)
        self.records.append(rec)
        metrics = route_metrics(rec)
        self.pub[C.ROUTE_METRICS.name].publish(M.route_metrics_msg(rec.to_dict(), metrics, ns))
        self.get_logger().info(f"route {len(self.records)} ended: {rec.end_reason}, "
                               f"completion {rec.completion:.2f}")
        self._write_routes()

    def _write_routes(self) -> None:
        out = self.params.routes_out
        if not out:
            return
        path = Path(out)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = {"town": self.town.name, "density": self.params.density, "seed": self.params.seed,
                "mode": self.params.mode, "steps": self.steps_total,
                "routes": [r.to_dict() for r in self.records], "latency_ms": self.latencies_ms}
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        os.replace(tmp, path)

    def close(self) -> None:
        self._write_routes()
        self.world.close()


main = node_main(SimBridgeNode, "sim_bridge_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
