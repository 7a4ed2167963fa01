"""sim_bridge_node: owns the SUMO world; publishes every step's state, applies the command.

Per step it publishes ``/clock``, the ego (odometry and the exact ego-state table), the tracked
objects, the stop lines, the route (on change), the O_c + O_p layers (drawn by the same
``ObservationBuilder`` the offline env uses) and, when a route ends, its metrics. The logic
(start-up handshake, lockstep / realtime stepping, the episode loop) is
:mod:`gp3_ros.nodes.bridge_core`; this node converts messages and calls it.
"""

from __future__ import annotations

import dataclasses
import sys
import time

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.bridge_core import BridgeLoop, StartupGate
from gp3_ros.nodes.common import Gp3Node, node_main
from gp3_ros.nodes.settings import parse_await
from gp3_ros.nodes.sim_clock import SimClockWriter
from gp3_ros.observation.builder import load_observation_config, make_observation_builder
from gp3_ros.world.towns import resolve_town
from gp3_ros.world.world import DrivingWorld, load_world_config


class SimBridgeNode(Gp3Node):
    stamped_status = True
    gates_its_start = True

    def __init__(self) -> None:
        super().__init__("sim_bridge_node")

        p = self.params
        wcfg = load_world_config(p.world_config or None)
        # Routes are judged one by one (each has its own time limit), as in `gp3 drive`.
        world_config = dataclasses.replace(wcfg, max_episode_steps=10 ** 9)
        self.town = resolve_town(None if p.net else p.town, p.net or None)
        ocfg = load_observation_config(p.observation_config or None)
        self.world = DrivingWorld(world_config, self.town, p.density, p.seed)
        # O_c + O_p only: the builder keeps the past frames, no track histories (the
        # prediction node and the planner's fallback keep the process's one, nodes/tracks.py)
        self.builder = make_observation_builder(self.town, ocfg, track_history=False)
        self.gate = StartupGate(parse_await(p.await_matched, "await_matched"),
                                parse_await(p.await_publishers, "await_publishers"),
                                p.startup_settle_s, p.startup_timeout_s, time.monotonic())
        self.pub = {t.name: self.publisher(t) for t in
                    (C.CLOCK, C.ODOMETRY, C.EGO_STATE, C.OBJECTS, C.ROUTE, C.STOP_LINES,
                     C.CONTEXT_PAST, C.ROUTE_METRICS, C.VIZ_OBJECTS)}
        self.loop = BridgeLoop(self.world, self.builder, p, self.town.name, self._publish,
                               self._route_ended,
                               sim_clock=SimClockWriter(p.clock_out) if p.clock_out else None)
        self.subscribe(C.COMMAND, self._on_command)
        self._route_sent: np.ndarray | None = None
        self._running = False
        self._startup = self.create_timer(0.05, self._try_start)

    def _try_start(self) -> None:
        got = self.gate.check(self.unmatched, self.count_publishers, time.monotonic())
        if got == "timeout":
            missing = self.gate.missing(self.unmatched, self.count_publishers)
            self.get_logger().error(f"the stack did not come up: {missing}")
            self.status.set_state("error", "the stack did not come up", 0, missing=missing)
            self.finish(1)
        if got != "go":
            return
        self._startup.cancel()
        self._running = True
        self.loop.start()
        self.status.set_state("ok", "driving", self.loop.waiting_ns)
        if self.params.mode == "realtime":
            self.create_timer(1.0 / self.params.rate_hz, self._realtime_step)
        else:
            self.create_timer(1.0, self._lockstep_watch)

    def _publish(self, state, step: int, episode: int, ns: int) -> None:
        pub = self.pub
        # What the prediction node needs goes first, so that it predicts while the layers are
        # drawn here: the objects, then the ego state (on which the nodes downstream complete a
        # step), then the rest.
        pub[C.OBJECTS.name].publish(M.objects_to_msg(state.vehicles, state.pedestrians, ns))
        pub[C.EGO_STATE.name].publish(M.ego_to_msg(state.ego, step, episode, ns))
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
        self.status.tick(ns)

    def _route_ended(self, record: dict, metrics: dict, ns: int) -> None:
        self.pub[C.ROUTE_METRICS.name].publish(M.route_metrics_msg(record, metrics, ns))
        self.get_logger().info(f"route {len(self.loop.records)} ended: {record['end_reason']}, "
                               f"completion {record['completion']:.2f}")

    def _on_command(self, msg) -> None:
        try:
            action, ns = M.command_from_msg(msg)
        except InputError as e:
            self.reject("command", e)
            return
        if self._running:
            self.loop.on_command(action, ns)
            self._check_done()

    def _realtime_step(self) -> None:
        self.loop.realtime_tick()
        self._check_done()

    def _lockstep_watch(self) -> None:
        if self.loop.overdue():
            self.get_logger().error(f"no command for stamp {self.loop.waiting_ns} within "
                                    f"{self.params.command_timeout_s} s: giving up")
            self.status.set_state("error", "no command: giving up", self.loop.waiting_ns)
            self.finish(1)

    def _check_done(self) -> None:
        if self.loop.done:
            self.finish(0)

    def status_values(self) -> dict:
        lp = self.loop
        return {"steps": lp.steps_total, "episode": lp.episode, "routes": len(lp.records),
                "commands": lp.commands, "deadline_misses": lp.deadline_misses}

    def close(self) -> None:
        self.loop.write_routes()
        if self.loop.sim_clock is not None:
            self.loop.sim_clock.close()
        self.world.close()


main = node_main(SimBridgeNode, "sim_bridge_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
