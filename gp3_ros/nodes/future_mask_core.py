"""The future-mask node's logic, without DDS: which prediction each step's O_f draws, and when.

``future_mask_node`` converts messages and calls :class:`FutureMaskCore`: ``on_ego`` for every
ego state, ``on_prediction`` for every prediction; ``publish(ns, layers, ego)`` is called for
each O_f drawn. ``match="exact"`` (lockstep) draws a step once the prediction of the step that
:func:`~gp3_ros.prediction.cadence.prediction_step_for` names has come (bit for bit the offline
O_f); ``match="latest"`` (realtime) draws it with the newest prediction made at or before it.
Drawing a step drops the older ones still waiting; a prediction too old to advance that far is
rejected.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Callable

from gp3_ros.core.errors import InputError
from gp3_ros.prediction.cadence import advance_predictions, prediction_step_for

#: ego states waiting for their prediction (older ones are dropped)
MAX_PENDING = 64
#: predictions kept
MAX_PREDICTIONS = 8


class FutureMaskCore:
    def __init__(self, render: Callable, every_steps: int, steps_rendered: int, match: str,
                 publish: Callable[[int, object, object], None],
                 reject: Callable[[str, Exception, int], None] = lambda what, e, ns: None,
                 lag_steps: int = 0):
        self.render, self.publish, self.reject = render, publish, reject
        self.every, self.steps, self.match = int(every_steps), int(steps_rendered), match
        self.lag = int(lag_steps)
        self.egos: OrderedDict[int, tuple] = OrderedDict()  # ns -> (ego, step, episode)
        self.step_ns: dict[tuple[int, int], int] = {}  # (episode, step) -> ns
        self.preds: OrderedDict[int, object] = OrderedDict()  # ns -> PredictedTrajectories
        self.rendered = 0

    def on_ego(self, ns: int, ego, step: int, episode: int) -> None:
        self.egos[ns] = (ego, step, episode)
        self.step_ns[(episode, step)] = ns
        while len(self.egos) > MAX_PENDING:
            self.egos.popitem(last=False)
        if len(self.step_ns) > 4 * MAX_PENDING:
            for key in list(self.step_ns)[:MAX_PENDING]:
                del self.step_ns[key]
        self._render_ready()

    def on_prediction(self, ns: int, pred) -> None:
        self.preds[ns] = pred
        while len(self.preds) > MAX_PREDICTIONS:
            self.preds.popitem(last=False)
        self._render_ready()

    def prediction_for(self, ns: int, step: int, episode: int):
        """(stamp it was made at, prediction) that O_f of this step draws, or (None, None)."""
        if self.match == "exact":
            made = self.step_ns.get((episode, prediction_step_for(step, self.every, self.lag)))
            return (made, self.preds[made]) if made in self.preds else (None, None)
        made = max((t for t in self.preds if t <= ns), default=None)
        return (made, self.preds[made]) if made is not None else (None, None)

    def _render_ready(self) -> None:
        for ns in list(self.egos):
            if ns not in self.egos:
                continue
            ego, step, episode = self.egos[ns]
            made, pred = self.prediction_for(ns, step, episode)
            if pred is None:
                continue
            try:
                adv = advance_predictions(pred, (ns - made) / 1e9, self.steps)
            except InputError as e:  # realtime: the newest prediction is too old
                self.reject("predictions", e, ns)
                del self.egos[ns]
                continue
            layers = self.render(adv, ego)
            del self.egos[ns]
            for old in [t for t in self.egos if t < ns]:
                del self.egos[old]  # never draw an older step after a newer one
            self.rendered += 1
            self.publish(ns, layers, ego)
