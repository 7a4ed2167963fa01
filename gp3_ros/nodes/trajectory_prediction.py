"""trajectory_prediction_node: tracked objects + ego state -> predicted trajectories.

Predicts from the process's track histories (:mod:`gp3_ros.nodes.tracks`: a
:class:`~gp3_ros.prediction.routing.PredictionRouter`, the object the offline observation builder
uses; one per process, shared with the planner's fallback when composed), with the shipped learned
models (or constant velocity / nobody), on the steps of the cadence ``prediction.every_steps`` of
the observation config (2.5 Hz by default). The predictions carry the stamp of the step they were
made for and each agent's position then (step 0 of the table), which the future_mask_node
interpolates from.
"""

from __future__ import annotations

import sys

from gp3_ros.nodes import contract as C
from gp3_ros.nodes import messages as M
from gp3_ros.nodes.common import Gp3Node, node_main
from gp3_ros.nodes.sync import StepInputs
from gp3_ros.nodes.tracks import release, shared_tracks


class TrajectoryPredictionNode(Gp3Node):
    stamped_status = True

    def __init__(self) -> None:
        super().__init__("trajectory_prediction_node")
        # torch, networkx, gymnasium: loaded on first use, not when this module is imported
        from gp3_ros.observation.builder import load_observation_config
        from gp3_ros.prediction.cadence import is_prediction_step
        from gp3_ros.prediction.routing import per_class_predictors

        p = self.params
        if p.predictor == "graph":
            import torch

            torch.set_num_threads(p.torch_threads)
        self.ocfg = load_observation_config(p.observation_config or None)
        c = self.ocfg
        # the one vocabulary: graph | cv | none
        self.predictors = per_class_predictors(p.predictor, c.prediction.baseline, c.future.steps)
        self.tracks = shared_tracks(c.prediction, c.future)
        self.every = c.prediction.every_steps
        self._is_due = is_prediction_step
        self.predictions = 0
        self.pub = self.publisher(C.PREDICTIONS)
        self.viz = self.publisher(C.VIZ_PREDICTIONS) if p.publish_viz else None
        self.tracks.listen(self._on_step)
        self.subscribe_steps(feed=self.tracks.feed)
        self.status.set_state("ok", "predicting")

    def status_values(self) -> dict:
        return {"predictions": getattr(self, "predictions", 0)}

    def _on_step(self, s: StepInputs) -> None:
        if self._is_due(s.step, self.every):
            pred = self.tracks.predict((s.ego.x, s.ego.y), self.predictors)
            self.pub.publish(M.predictions_to_msg(pred, s.ns))
            self.predictions += 1
            if self.viz is not None:
                self.viz.publish(M.prediction_markers(pred, s.ns))

    def close(self) -> None:
        if getattr(self, "tracks", None) is not None:
            release(self.tracks, self._on_step)
            self.tracks = None


main = node_main(TrajectoryPredictionNode, "trajectory_prediction_node", __doc__.split("\n")[0])

if __name__ == "__main__":
    sys.exit(main())
