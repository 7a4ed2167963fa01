"""future_mask_node: predicted trajectories + ego state -> the future occupancy layers O_f.

For the ego state of step t it draws, with the offline builder's FutureMaskGenerator, the
prediction of the step t_p that ``gp3_ros.prediction.cadence.prediction_step_for`` names, advanced
to t (``advance_predictions``), so O_f equals the offline observation's bit for bit.
``match: exact`` waits for that prediction (lockstep); ``match: latest`` uses the newest one made
at or before t (realtime). Steps whose prediction never
comes get no O_f here: the planner's watchdog decides what then happens.
"""

from __future__ import annotations

import sys
from collections import OrderedDict

from gp3_ros.core.errors import InputError
from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import Gp3Node, node_main

MAX_PENDING = 64


class FutureMaskNode(Gp3Node):
    stamped_status = True

    def __init__(self) -> None:
        super().__init__("future_mask_node")
        from gp3_ros.observation.bev import BevGeometry
        from gp3_ros.observation.builder import load_observation_config
        from gp3_ros.observation.future_masks import FutureMaskGenerator
        from gp3_ros.prediction.cadence import advance_predictions, prediction_step_for

        p = self.params
        self.ocfg = c = load_observation_config(p.observation_config or None)
        self.dt = c.prediction.stride_steps * 0.1
        self.gen = FutureMaskGenerator(c.future, c.bev, self.dt)
        self.geom = BevGeometry(c.bev)
        self.every = c.prediction.every_steps
        # a lag the observation config sets (docs/ros.md, Speed); the shipped config has none: 0
        self.lag = getattr(c.prediction, "lag_steps", 0)
        self.steps = c.future.steps
        self._advance = advance_predictions
        self._applies = prediction_step_for
        self.egos: OrderedDict[int, tuple] = OrderedDict()  # ns -> (ego, step, episode)
        self.step_ns: dict[tuple[int, int], int] = {}  # (episode, step) -> ns
        self.preds: OrderedDict[int, object] = OrderedDict()  # ns -> PredictedTrajectories
        self.rendered = 0
        self.pub = self.publisher(C.FUTURE)
        self.viz = self.publisher(C.VIZ_FUTURE) if p.publish_viz else None
        self.subscribe_steps(on_ego=self._on_ego)
        self.subscribe(C.PREDICTIONS, self._on_predictions)
        self.status.set_state("ok", "drawing O_f")

    def status_values(self) -> dict:
        return {"rendered": getattr(self, "rendered", 0)}

    def _on_ego(self, ns: int, ego, step: int, episode: int) -> None:
        self.egos[ns] = (ego, step, episode)
        self.step_ns[(episode, step)] = ns
        while len(self.egos) > MAX_PENDING:
            self.egos.popitem(last=False)
        if len(self.step_ns) > 4 * MAX_PENDING:
            for key in list(self.step_ns)[:MAX_PENDING]:
                del self.step_ns[key]
        self._render_ready()

    def _on_predictions(self, msg) -> None:
        try:
            pred, ns = M.predictions_from_msg(msg, self.dt)
        except InputError as e:
            self.reject("predictions", e)
            return
        self.preds[ns] = pred
        while len(self.preds) > 8:
            self.preds.popitem(last=False)
        self._render_ready()

    def _prediction_for(self, ns: int, step: int, episode: int):
        if self.params.match == "exact":
            made = self.step_ns.get((episode, self._applies(step, self.every, self.lag)))
            return (made, self.preds[made]) if made in self.preds else (None, None)
        made = max((t for t in self.preds if t <= ns), default=None)
        return (made, self.preds[made]) if made is not None else (None, None)

    def _render_ready(self) -> None:
        for ns in list(self.egos):
            if ns not in self.egos:
                continue
            ego, step, episode = self.egos[ns]
            made, pred = self._prediction_for(ns, step, episode)
            if pred is None:
                continue
            try:
                adv = self._advance(pred, (ns - made) / 1e9, self.steps)
            except InputError as e:  # realtime: the newest prediction is too old
                self.reject("predictions", e, ns)
                del self.egos[ns]
                continue
            layers = self.gen.render(adv, ego)
            del self.egos[ns]
            for old in [t for t in self.egos if t < ns]:
                del self.egos[old]  # never draw an older step after a newer one
            self.pub.publish(M.layers_to_image(layers, ns))
            self.rendered += 1
            if self.viz is not None:
                self.viz.publish(M.occupancy_msg(layers, self.geom.crop_to_world(
                    ego.x, ego.y, ego.yaw), self.geom.ppm, ns))


main = node_main(FutureMaskNode, "future_mask_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
