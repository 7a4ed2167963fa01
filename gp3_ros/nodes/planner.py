"""planner_node: O_c + O_p layers, O_f layers and the ego state -> the control command.

For each step it assembles the observation exactly as the offline env does (layers concatenated
in channel order, O_m from the ego state) and publishes ``load_policy(policy).act``'s [acc,
steer] stamped with the step's stamp. The step table, the constant-velocity fallback for a
missing O_f and the safe-stop watchdog are :mod:`gp3_ros.nodes.planner_core`; this node converts
messages and calls it. Its status on ``/diagnostics``: 1 Hz of sim time with the counters, and at
once on entering the fallback, a safe stop and recovery.
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np

from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import Gp3Node, node_main
from gp3_ros.nodes.planner_core import FallbackFuture, PlannerCore
from gp3_ros.nodes.tracks import release, shared_tracks
from gp3_ros.observation.bev import BevGeometry
from gp3_ros.observation.builder import channel_table_of, load_observation_config
from gp3_ros.observation.future_masks import FutureMaskGenerator
from gp3_ros.observation.render import composite


class PlannerNode(Gp3Node):
    stamped_status = True

    def __init__(self) -> None:
        super().__init__("planner_node")
        # torch, cv2: loaded on first use, not when this module is imported
        import torch

        from gp3_ros.policy import load_policy

        p = self.params
        torch.set_num_threads(p.torch_threads)
        self.policy = load_policy(p.policy)
        c = self.policy.observation_config
        if p.observation_config:
            run = load_observation_config(p.observation_config)
            # the run may choose which prediction O_f draws (prediction.lag_steps), nothing else
            same = dataclasses.replace(run, prediction=dataclasses.replace(
                run.prediction, lag_steps=c.prediction.lag_steps))
            if same != c:
                raise ConfigError(f"planner_node: observation_config "
                                  f"{p.observation_config} differs from the one policy "
                                  f"{p.policy} was trained with")
            c = run
        self.ocfg = c
        self.geom = BevGeometry(c.bev)
        gen = FutureMaskGenerator(c.future, c.bev, c.prediction.stride_steps * 0.1)
        self.channel_names = [row[0] for row in channel_table_of(c)]
        self.n_future = gen.n_channels
        self.n_context_past = len(self.channel_names) - self.n_future
        self.tracks = shared_tracks(c.prediction, c.future)  # the process's one (compose)
        # the fallback's O_f: the observation config's cadence and lag, as the future-mask node
        fallback = FallbackFuture(self.tracks, gen, c.prediction.every_steps,
                                  c.prediction.lag_steps)
        self.pub = self.publisher(C.COMMAND)
        self.viz = self.publisher(C.VIZ_BEV) if p.publish_viz else None
        self._viz_count = 0
        if self.viz is not None:  # its first O_f heat imports matplotlib (0.1 s): now, not mid-run
            self._composite(np.full((len(self.channel_names), self.geom.height,
                                     self.geom.width), 255, np.uint8))
        self.core = PlannerCore(
            p, lambda ego, bev: self.policy.act(bev, M.measurements(ego)), self.n_future,
            self.policy.prediction != "none" and self.n_future > 0, fallback, self.status,
            self._publish_command, self._acted, self.reject,
            zeros_shape=(self.geom.height, self.geom.width))
        self.tracks.listen(self.core.on_step)
        self.subscribe_steps(on_ego=self.core.on_ego, feed=self.tracks.feed)
        self.subscribe(C.CONTEXT_PAST, self._on_layers)
        self.subscribe(C.FUTURE, self._on_future)
        self.create_timer(1.0 / p.watchdog_hz, self.core.watchdog)
        self.get_logger().info(f"policy {p.policy} (O_f: {self.policy.prediction})")

    def status_values(self) -> dict:
        core = getattr(self, "core", None)
        return core.counters() if core is not None else {}

    def close(self) -> None:
        if getattr(self, "tracks", None) is not None:
            core = getattr(self, "core", None)
            release(self.tracks, *([core.on_step] if core is not None else []))
            self.tracks = None

    def _on_layers(self, msg) -> None:
        g = self.geom
        try:
            layers, ns = M.layers_from_image(msg, self.n_context_past, g.height, g.width,
                                             "context/past layers")
        except InputError as e:
            self.reject("context/past layers", e)
            return
        self.core.on_layers(ns, layers)

    def _on_future(self, msg) -> None:
        try:
            layers, ns = M.layers_from_image(msg, self.n_future, self.geom.height,
                                             self.geom.width, "future layers")
        except InputError as e:
            self.reject("future layers", e)
            return
        self.core.on_future(ns, layers)

    def _publish_command(self, ns: int, action: np.ndarray) -> None:
        self.pub.publish(M.command_to_msg(action, ns))

    def _acted(self, ns: int, bev: np.ndarray) -> None:
        if self.viz is None:
            return
        self._viz_count += 1
        if self._viz_count % self.params.viz_every_steps:
            return

        self.viz.publish(M.rgb_image(self._composite(bev), ns))

    def _composite(self, bev: np.ndarray) -> np.ndarray:
        p = self.ocfg.past
        values = {"green": p.green_value, "yellow": p.yellow_value, "red": p.red_value}
        if not p.stop_signs_channel:
            values["stop_sign"] = p.stop_sign_value
        return composite(bev, self.channel_names, self.geom, values)


main = node_main(PlannerNode, "planner_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
