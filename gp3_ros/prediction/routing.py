"""Which predictor predicts whom: per-class routing, range filtering, batching, concatenation.

One :class:`PredictionRouter` is used by the observation builder (offline env, trainer) and by the
ROS ``trajectory_prediction_node`` alike, so both predict exactly the same agents with the same
predictor calls::

    router = PredictionRouter(predictors, classes=[VEHICLE, PEDESTRIAN], ...)
    router.reset()                      # new episode
    router.push(vehicles, pedestrians)  # every 0.1 s step (keeps the per-track histories)
    pred = router.predict(ego_xy)       # agents within range_m of the ego, all classes

Agents are predicted when they are within ``range_m`` of the ego now. One ``predict`` call per
distinct predictor object: with one predictor for both classes, vehicles and pedestrians go in one
batch. Every returned :class:`PredictedTrajectories` carries ``origin_xy`` (each agent's position
at the prediction time), the time-0 point :func:`gp3_ros.prediction.cadence.advance_predictions`
interpolates from.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.state import PEDESTRIAN, VEHICLE, AgentArray
from gp3_ros.prediction.baselines import (ConstantVelocityPredictor, KinematicBaselineConfig,
                                        NoPrediction)
from gp3_ros.prediction.history import TrackHistory
from gp3_ros.prediction.interface import AgentHistories, PredictedTrajectories

#: the one vocabulary of predictors (a policy's prediction mode, the prediction node's
#: ``predictor`` parameter, ``gp3 render --predictor``): O_f from the learned graph predictor with
#: its shipped weights, from constant velocity, or none (empty O_f)
PREDICTION_MODES = ("graph", "cv", "none")
#: the names :func:`resolve_predictor` accepts: the modes, and ``constant_velocity`` (the older
#: spelling of ``cv``)
PREDICTOR_NAMES = PREDICTION_MODES + ("constant_velocity",)


def resolve_predictor(predictor: Any, cv: Any = None) -> Any:
    """A predictor name (:data:`PREDICTOR_NAMES`) becomes its object; anything else (an object,
    a per-class dict, None) is passed through.

    ``"cv"``: ``cv``, the caller's constant-velocity predictor, whose config lives in the
    observation config; None leaves the choice to the caller (the router's default, which is
    constant velocity): so None and ``"cv"`` are the same predictor. ``"none"``:
    :class:`~gp3_ros.prediction.baselines.NoPrediction`. ``"graph"``: a GraphPredictor."""
    if not isinstance(predictor, str):
        return predictor
    if predictor in ("cv", "constant_velocity"):
        return cv
    if predictor == "none":
        return NoPrediction()
    if predictor == "graph":
        from gp3_ros.prediction.graph.predictor import GraphPredictor  # imports torch: on demand

        return GraphPredictor()
    raise InputError(f"predictor = {predictor!r} is not known (known: "
                     f"{', '.join(PREDICTOR_NAMES)})")


def per_class_predictors(predictor: Any, baseline: KinematicBaselineConfig,
                         min_horizon: int = 0) -> dict[int, Any]:
    """``{VEHICLE: p, PEDESTRIAN: p}`` from None (constant velocity), one object for both, or a
    dict ``{"vehicle": p, "pedestrian": p}`` (a missing class gets constant velocity)."""
    base = ConstantVelocityPredictor(baseline)
    predictor = resolve_predictor(predictor, base)
    if predictor is None:
        out = {VEHICLE: base, PEDESTRIAN: base}
    elif isinstance(predictor, dict):
        unknown = set(predictor) - {"vehicle", "pedestrian"}
        if unknown:
            raise InputError(f"predictor class {sorted(unknown)[0]!r} is not known "
                             "(vehicle, pedestrian)")
        out = {VEHICLE: resolve_predictor(predictor.get("vehicle"), base) or base,
               PEDESTRIAN: resolve_predictor(predictor.get("pedestrian"), base) or base}
    else:
        out = {VEHICLE: predictor, PEDESTRIAN: predictor}
    for p in out.values():
        if getattr(p, "horizon", 0) < min_horizon:
            raise ConfigError(f"future.steps = {min_horizon} exceeds the "
                              f"{type(p).__name__} horizon {getattr(p, 'horizon', None)}")
    return out


def concat_predictions(parts: list[PredictedTrajectories]) -> PredictedTrajectories:
    """One PredictedTrajectories of several (modes kept when every part has the same count;
    ``origin_xy`` kept when every part has one)."""
    t = min(p.horizon for p in parts)
    cat = np.concatenate
    modes = [p.mode_xy is not None and p.mode_prob is not None for p in parts]
    same_m = all(modes) and len({p.mode_xy.shape[1] for p in parts}) == 1
    mode_xy = mode_sigma = mode_prob = None
    if same_m:
        mode_xy = cat([p.mode_xy[:, :, :t] for p in parts])
        mode_prob = cat([p.mode_prob for p in parts])
        if all(p.mode_sigma is not None for p in parts):
            mode_sigma = cat([p.mode_sigma[:, :, :t] for p in parts])
    origin = (cat([p.origin_xy for p in parts]) if all(p.origin_xy is not None for p in parts)
              else None)
    return PredictedTrajectories(cat([p.ids for p in parts]), cat([p.agent_class for p in parts]),
                                 cat([p.xy[:, :t] for p in parts]),
                                 cat([p.sigma[:, :t] for p in parts]), parts[0].dt,
                                 mode_xy, mode_sigma, mode_prob, origin)


def _with_origin(pred: PredictedTrajectories, h: AgentHistories) -> PredictedTrajectories:
    """Attach each agent's current position (the trajectory's time-0 point)."""
    if pred.origin_xy is not None:
        return pred
    now = h.xy[:, -1]
    if len(pred) == len(h) and np.array_equal(pred.ids, h.ids):
        pred.origin_xy = now
    else:  # a predictor that reordered or dropped agents
        order = np.argsort(h.ids, kind="stable")
        pos = np.searchsorted(h.ids[order], pred.ids)
        pos = order[np.minimum(pos, len(order) - 1)]
        if len(h) == 0 or not np.array_equal(h.ids[pos], pred.ids):
            raise InputError(f"{len(pred)} predicted ids are not among the {len(h)} agents "
                             "given to the predictor")
        pred.origin_xy = now[pos]
    return pred


class PredictionRouter:
    """Per-class track histories and predictors (see the module docstring)."""

    def __init__(self, predictors: dict[int, Any], classes: list[int], history_length: int = 8,
                 stride_steps: int = 4, range_m: float = 50.0, horizon: int = 7,
                 dt_step: float = 0.1):
        self.predictors = predictors
        self.classes = list(classes)
        self.range_m = float(range_m)
        self.horizon = int(horizon)
        self.tracks = {VEHICLE: TrackHistory(history_length, stride_steps, dt_step),
                       PEDESTRIAN: TrackHistory(history_length, stride_steps, dt_step)}
        self._now = {VEHICLE: np.zeros((0, 2)), PEDESTRIAN: np.zeros((0, 2))}

    @classmethod
    def from_config(cls, prediction_config, future_config, predictor: Any = None
                    ) -> "PredictionRouter":
        """From ``ObservationConfig.prediction`` / ``.future`` and a predictor spec (see
        :func:`per_class_predictors`)."""
        p = prediction_config
        preds = per_class_predictors(predictor, p.baseline, future_config.steps)
        return cls(preds, future_config.class_ids, p.history_length, p.stride_steps, p.range_m,
                   p.baseline.horizon)

    @property
    def dt(self) -> float:
        """Seconds between history samples and between predicted steps (0.4 s)."""
        return self.tracks[VEHICLE].dt

    @property
    def steps_pushed(self) -> int:
        """Steps pushed since the last reset."""
        return self.tracks[VEHICLE]._frames

    def reset(self) -> None:
        for t in self.tracks.values():
            t.reset()
        self._now = {VEHICLE: np.zeros((0, 2)), PEDESTRIAN: np.zeros((0, 2))}

    def push(self, vehicles: AgentArray, pedestrians: AgentArray) -> None:
        """One 0.1 s step of both classes (the histories copy what they keep)."""
        self.tracks[VEHICLE].push(vehicles, VEHICLE)
        self.tracks[PEDESTRIAN].push(pedestrians, PEDESTRIAN)
        self._now = {VEHICLE: vehicles.xy.copy(), PEDESTRIAN: pedestrians.xy.copy()}

    def predict(self, ego_xy, predictors: dict[int, Any] | None = None) -> PredictedTrajectories:
        """Predictions for the agents of ``classes`` within ``range_m`` of ``ego_xy`` now, with
        ``predictors`` (per class, as :func:`per_class_predictors` makes them) instead of the
        router's own when given: several consumers predict from one set of histories."""
        predictors = self.predictors if predictors is None else predictors
        ego = np.asarray(ego_xy, float)[:2]
        r2 = self.range_m ** 2
        batches: dict[int, tuple[Any, list[AgentHistories]]] = {}
        for cls in self.classes:
            xy = self._now[cls]
            if xy.shape[0] == 0:
                continue
            d = xy - ego
            if not ((d[:, 0] ** 2 + d[:, 1] ** 2) <= r2).any():
                continue  # nobody of this class in range now: skip the history lookup
            h = self.tracks[cls].histories()
            d = h.xy[:, -1] - ego
            near = (d[:, 0] ** 2 + d[:, 1] ** 2) <= r2
            if near.any():
                predictor = predictors[cls]
                batches.setdefault(id(predictor), (predictor, []))[1].append(h.select(near))
        parts = []
        for predictor, hs in batches.values():
            h = hs[0] if len(hs) == 1 else AgentHistories(
                np.concatenate([x.ids for x in hs]), np.concatenate([x.agent_class for x in hs]),
                np.concatenate([x.xy for x in hs]), np.concatenate([x.valid for x in hs]), hs[0].dt)
            pred = predictor.predict(h)
            if not isinstance(predictor, ConstantVelocityPredictor):
                pred.check()  # a foreign predictor's output is validated, ours is trusted
            parts.append(_with_origin(pred, h))
        if not parts:
            empty = PredictedTrajectories.empty(self.horizon, self.dt)
            empty.origin_xy = np.zeros((0, 2))
            return empty
        return parts[0] if len(parts) == 1 else concat_predictions(parts)
