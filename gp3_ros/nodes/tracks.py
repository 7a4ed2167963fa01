"""The one set of track histories of a process of the stack (pure Python, no rclpy).

The prediction node predicts from the tracked objects' histories, and the planner's
constant-velocity fallback does too. Both keep them through :class:`ProcessTracks`: one
:class:`~gp3_ros.prediction.routing.PredictionRouter` (a track history per class) fed once per
complete step by one :class:`~gp3_ros.nodes.sync.StepFeed`, whichever of the process's nodes
receives the step's messages first; every consumer is called right after the step is in, and
predicts through :meth:`ProcessTracks.predict` with its own predictors. Nodes of one process
get the same one from :func:`shared_tracks` (``gp3 stack --compose``: one for the whole stack);
the bridge keeps none (its observation builder only renders).
"""

from __future__ import annotations

from typing import Any, Callable

from gp3_ros.nodes.sync import StepFeed, StepInputs, feed_histories
from gp3_ros.prediction.routing import PredictionRouter


class ProcessTracks:
    """Per-class track histories of ``ObservationConfig.prediction`` / ``.future``, fed by
    :attr:`feed` (``put("ego", ...)`` / ``put("objects", ...)``) or :meth:`step`."""

    def __init__(self, prediction_config, future_config):
        # its own predictors: the configured constant velocity (what predict(None) uses)
        self.router = PredictionRouter.from_config(prediction_config, future_config, None)
        self.feed = StepFeed(self.step)
        self.consumers: list[Callable[[StepInputs], None]] = []
        self.users = 0  # nodes holding it (shared_tracks / release)
        self._last_ns: int | None = None

    def listen(self, on_step: Callable[[StepInputs], None]) -> None:
        """Call ``on_step(StepInputs)`` after every step is in the histories."""
        self.consumers.append(on_step)

    def step(self, s: StepInputs) -> None:
        """One complete step: into the histories (once: a step seen already is ignored), then
        to every consumer."""
        if self._last_ns is not None and s.ns <= self._last_ns:
            return
        self._last_ns = s.ns
        feed_histories(self.router, s)
        for on_step in self.consumers:
            on_step(s)

    def predict(self, ego_xy, predictors: dict[int, Any] | None = None):
        """The router's prediction of the agents in range of ``ego_xy`` now, with
        ``predictors`` (per class, :func:`~gp3_ros.prediction.routing.per_class_predictors`)
        instead of the router's constant velocity when given."""
        return self.router.predict(ego_xy, predictors)


_SHARED: dict[str, ProcessTracks] = {}


def shared_tracks(prediction_config, future_config) -> ProcessTracks:
    """This process's track histories for that configuration (made on first use); give it
    back with :func:`release` when the node closes."""
    key = repr((prediction_config, future_config))
    tracks = _SHARED.get(key)
    if tracks is None:
        tracks = _SHARED[key] = ProcessTracks(prediction_config, future_config)
    tracks.users += 1
    return tracks


def release(tracks: ProcessTracks, *consumers: Callable[[StepInputs], None]) -> None:
    """A node is done with ``tracks`` (and its ``consumers`` are no longer called); the last
    one forgets them."""
    tracks.consumers = [c for c in tracks.consumers if c not in consumers]
    tracks.users -= 1
    if tracks.users <= 0:
        for key in [k for k, t in _SHARED.items() if t is tracks]:
            del _SHARED[key]
