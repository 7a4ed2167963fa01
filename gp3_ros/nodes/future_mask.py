"""future_mask_node: predicted trajectories + ego state -> the future occupancy layers O_f.

For the ego state of step t it draws, with the offline builder's FutureMaskGenerator, the
prediction of the step t_p that ``gp3_ros.prediction.cadence.prediction_step_for`` names, advanced
to t (``advance_predictions``), so O_f equals the offline observation's bit for bit.
``match: exact`` waits for that prediction (lockstep); ``match: latest`` uses the newest one made
at or before t (realtime). Steps whose prediction never
comes get no O_f here: the planner's watchdog decides what then happens. The matching is
:mod:`gp3_ros.nodes.future_mask_core`; this node converts messages and calls it.
"""

from __future__ import annotations

import sys

from gp3_ros.core.errors import InputError
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import Gp3Node, node_main
from gp3_ros.nodes.future_mask_core import FutureMaskCore


class FutureMaskNode(Gp3Node):
    stamped_status = True

    def __init__(self) -> None:
        super().__init__("future_mask_node")
        # networkx, gymnasium, numpy (via gp3_ros.observation): loaded on first use, not at import
        from gp3_ros.observation.bev import BevGeometry
        from gp3_ros.observation.builder import load_observation_config
        from gp3_ros.observation.future_masks import FutureMaskGenerator

        p = self.params
        self.ocfg = c = load_observation_config(p.observation_config or None)
        self.dt = c.prediction.stride_steps * 0.1
        gen = FutureMaskGenerator(c.future, c.bev, self.dt)
        self.geom = BevGeometry(c.bev)
        # which prediction O_f draws: the observation config's cadence and lag, as offline
        self.core = FutureMaskCore(gen.render, c.prediction.every_steps, c.future.steps,
                                   p.match, self._publish, self.reject,
                                   c.prediction.lag_steps)
        self.pub = self.publisher(C.FUTURE)
        self.viz = self.publisher(C.VIZ_FUTURE) if p.publish_viz else None
        self.subscribe_steps(on_ego=self.core.on_ego)
        self.subscribe(C.PREDICTIONS, self._on_predictions)
        self.status.set_state("ok", "drawing O_f")

    def status_values(self) -> dict:
        core = getattr(self, "core", None)
        return {"rendered": core.rendered} if core is not None else {}

    def _on_predictions(self, msg) -> None:
        try:
            pred, ns = M.predictions_from_msg(msg, self.dt)
        except InputError as e:
            self.reject("predictions", e)
            return
        self.core.on_prediction(ns, pred)

    def _publish(self, ns: int, layers, ego) -> None:
        self.pub.publish(M.layers_to_image(layers, ns))
        if self.viz is not None:
            self.viz.publish(M.occupancy_msg(layers, self.geom.crop_to_world(
                ego.x, ego.y, ego.yaw), self.geom.ppm, ns))


main = node_main(FutureMaskNode, "future_mask_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
