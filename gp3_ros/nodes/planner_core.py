"""The planner's logic, without DDS: the pending-step table, the fallback, the safe-stop watchdog.

``planner_node`` converts messages and calls :class:`PlannerCore`: ``on_ego`` / ``on_layers`` /
``on_future`` per input, ``on_step`` with every complete ego + objects step once it is in the
process's track histories (:mod:`gp3_ros.nodes.tracks`, which the fallback predicts from),
``watchdog()`` from a timer. A step is acted on when its ego state, its O_c + O_p
layers and its O_f are there; the observation is assembled exactly as the offline env does
(layers in channel order, O_m from the ego state) and ``act(ego, bev)`` gives the command.

- O_f of a step missing after ``prediction_wait_s`` -> a constant-velocity O_f made here
  (:class:`FallbackFuture`, with the builder's cadence) or, with ``prediction_fallback: false``,
  the watchdog's safe stop. While on the fallback a step waits only ``FALLBACK_GRACE_S``; O_f
  arriving again ends it (a recovery).
- The ego state or the layers older than ``input_timeout_s``, or a step incomplete that long ->
  a safe stop command (full brake, straight), repeated once per timeout while it lasts.

Each transition (entering the fallback, a safe stop, recovery) is one status of the
:class:`~gp3_ros.nodes.status.StatusReporter` at once; the steps on the fallback are counted in
its 1 Hz status, never reported one by one.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from gp3_ros.core.errors import InputError
from gp3_ros.nodes.contract import STOP_ACTION
from gp3_ros.nodes.status import StatusReporter
from gp3_ros.nodes.sync import StepInputs
from gp3_ros.prediction.cadence import advance_predictions, prediction_step_for

#: seconds a step waits for O_f once the planner is on the fallback (predictions gone)
FALLBACK_GRACE_S = 0.02
FALLBACK_MESSAGE = "O_f missing: constant-velocity fallback"


class FallbackFuture:
    """Constant-velocity O_f from the tracked objects, with the observation's cadence: a
    prediction on every cadence step of the histories (cheap), drawn advanced to the step that
    asks, as :func:`~gp3_ros.prediction.cadence.prediction_step_for` says. ``tracks``: the
    process's :class:`~gp3_ros.nodes.tracks.ProcessTracks` (its constant velocity), which call
    :meth:`on_step` after each step is in."""

    def __init__(self, tracks, generator, every_steps: int, lag_steps: int = 0):
        self.tracks, self.gen = tracks, generator
        self.every, self.lag = int(every_steps), int(lag_steps)
        self.preds: dict[int, tuple[int, object]] = {}  # step -> (ns, prediction)
        self.last_ns = -1

    def on_step(self, s: StepInputs) -> None:
        if s.new_episode:
            self.preds.clear()
        if s.step % self.every == 0:
            self.preds[s.step] = (s.ns, self.tracks.predict((s.ego.x, s.ego.y)))
            for old in [k for k in self.preds if k < s.step - self.every - self.lag]:
                del self.preds[old]
        self.last_ns = s.ns

    def render(self, ns: int, ego, step: int):
        """O_f of the step stamped ``ns`` (None: that step is not in the histories yet)."""
        if self.last_ns < ns:
            return None
        got = self.preds.get(prediction_step_for(step, self.every, self.lag))
        if got is None:
            return None
        made, pred = got
        return self.gen.render(advance_predictions(pred, (ns - made) / 1e9,
                                                   self.gen.config.steps), ego)


def stack_layers(parts: list[np.ndarray]) -> np.ndarray:
    """The (C, H, W) uint8 layer stacks ``parts`` concatenated in channel order: equal to
    ``np.concatenate(parts)``, but stored channels-last (a transposed view of (H, W, C)), the
    policy network's layout, which the policy then takes without converting. The layers come
    channels-last in their messages: one interleaving copy (cv2.merge) where np.concatenate of
    the transposed views is a strided one (0.9 against 1.4 ms, plus 0.3 ms for the policy's
    conversion, for 15 + 6 x 192 x 192)."""
    if len(parts) == 1:
        return parts[0]
    # cv2: loaded on first use, not when this module is imported
    import cv2

    hwc = [np.ascontiguousarray(p.transpose(1, 2, 0)) for p in parts]
    c = sum(p.shape[2] for p in hwc)
    h, w = hwc[0].shape[:2]
    return cv2.merge(hwc).reshape(h, w, c).transpose(2, 0, 1)


class PlannerCore:
    """See the module docstring. ``params``: :class:`~gp3_ros.nodes.settings.PlannerConfig`;
    ``command(ns, action)`` publishes; ``acted(ns, bev)`` is told every observation acted on
    (the BEV view); ``clock``: monotonic seconds."""

    def __init__(self, params, act: Callable[[object, np.ndarray], np.ndarray], n_future: int,
                 uses_prediction: bool, fallback: FallbackFuture | None,
                 status: StatusReporter, command: Callable[[int, np.ndarray], None],
                 acted: Callable[[int, np.ndarray], None] = lambda ns, bev: None,
                 reject: Callable[[str, Exception, int], None] = lambda what, e, ns: None,
                 clock: Callable[[], float] = time.monotonic, zeros_shape=(0, 0)):
        self.p = params
        self.act = act
        self.n_future = int(n_future)
        self.uses_prediction = bool(uses_prediction)
        self.fallback = fallback
        self.status = status
        self._command_cb, self._acted_cb, self._reject = command, acted, reject
        self.clock = clock
        self._zeros_shape = tuple(zeros_shape)
        self.pending: dict[int, dict] = {}  # ns -> inputs of a step not commanded yet
        self.commanded = -1  # stamp of the last command
        self.last_input: float | None = None  # clock of the newest ego state / layers
        self.on_fallback = False
        self.stopped_for: int | None = None
        self.stop_reason = ""
        self._stop_sent = 0.0
        self.commands = 0
        self.fallback_steps = 0
        self.fallbacks = 0  # times the fallback was entered
        self.recoveries = 0
        self.stops = 0

    def counters(self) -> dict:
        return {"commands": self.commands, "fallback_steps": self.fallback_steps,
                "fallbacks": self.fallbacks, "recoveries": self.recoveries, "stops": self.stops}

    # ------------------------------------------------------------------ inputs
    def _slot(self, ns: int) -> dict | None:
        if ns <= self.commanded:
            return None  # late: that step was commanded already
        return self.pending.setdefault(ns, {"since": self.clock()})

    def on_ego(self, ns: int, ego, step: int, episode: int) -> None:
        self.last_input = self.clock()
        slot = self._slot(ns)
        if slot is not None:
            slot["ego"] = (ego, step, episode)
            self._try(ns)

    def on_layers(self, ns: int, layers: np.ndarray) -> None:
        self.last_input = self.clock()
        slot = self._slot(ns)
        if slot is not None:
            slot["layers"] = layers
            self._try(ns)

    def on_future(self, ns: int, layers: np.ndarray) -> None:
        slot = self._slot(ns)
        if slot is None:
            return
        slot["future"] = layers
        if self.on_fallback:
            self.on_fallback = False
            self.recoveries += 1
            self._state(ns, "predictions are back: driving")
        self._try(ns)

    def on_step(self, s: StepInputs) -> None:
        if self.fallback is not None:
            self.fallback.on_step(s)

    # ------------------------------------------------------------------ acting
    def _try(self, ns: int, force_fallback: bool = False) -> None:
        slot = self.pending.get(ns)
        if slot is None or "ego" not in slot or "layers" not in slot:
            return
        future = slot.get("future")
        if future is None and self.n_future > 0:
            if not force_fallback:
                return
            future = self._fallback_future(ns, slot)
            if future is None:
                return
        self._act(ns, slot, future)

    def _fallback_future(self, ns: int, slot: dict):
        ego, step, _ = slot["ego"]
        if not self.uses_prediction:
            return np.zeros((self.n_future,) + self._zeros_shape, np.uint8)
        if not self.p.prediction_fallback or self.fallback is None:
            return None
        layers = self.fallback.render(ns, ego, step)
        if layers is None:
            return None  # this step's objects are not in the histories yet
        if not self.on_fallback:
            self.on_fallback = True
            self.fallbacks += 1
            self._state(ns)
        self.fallback_steps += 1
        return layers

    def _act(self, ns: int, slot: dict, future) -> None:
        ego = slot["ego"][0]
        bev = stack_layers([slot["layers"]] + ([future] if future is not None else []))
        try:
            action = np.asarray(self.act(ego, bev), np.float64)
        except InputError as e:
            self._reject("observation", e, ns)
            return
        self._command(ns, action)
        self._acted_cb(ns, bev)

    def _command(self, ns: int, action: np.ndarray) -> None:
        self._command_cb(ns, action)
        self.commands += 1
        self.commanded = max(self.commanded, ns)
        self._drop_upto(ns)
        if self.stopped_for is not None:
            self.stopped_for = None
            self._state(ns, "inputs are back: driving")
        elif self.commands == 1:
            self._state(ns, "driving")

    def _drop_upto(self, ns: int) -> None:
        for old in [t for t in self.pending if t <= ns]:
            del self.pending[old]

    def _state(self, ns: int, ok_message: str | None = None) -> None:
        """Tell the status reporter the state now (a transition publishes at once)."""
        if self.stopped_for is not None:
            self.status.set_state("error", f"safe stop: {self.stop_reason}", ns)
        elif self.on_fallback:
            self.status.set_state("warn", FALLBACK_MESSAGE, ns)
        elif ok_message is not None:
            self.status.set_state("ok", ok_message, ns)

    # ------------------------------------------------------------------ watchdog
    def watchdog(self) -> None:
        now = self.clock()
        p = self.p
        for ns in sorted(self.pending):
            slot = self.pending.get(ns)
            if slot is None or "ego" not in slot or "layers" not in slot:
                continue
            age = now - slot["since"]
            if age >= p.prediction_wait_s or (self.on_fallback and age >= FALLBACK_GRACE_S):
                self._try(ns, force_fallback=True)
        if self.last_input is None:
            return  # nothing has started yet
        stale = now - self.last_input > p.input_timeout_s
        overdue = [ns for ns, s in self.pending.items() if now - s["since"] > p.input_timeout_s]
        if not (stale or overdue):
            return
        ns = max(overdue) if overdue else self.commanded
        if self.stopped_for == ns and now - self._stop_sent < p.input_timeout_s:
            return
        if stale:
            reason = "no ego state / layers"
            detail = f"none for {now - self.last_input:.2f} s"
        else:
            reason = "a step's inputs incomplete"
            have = sorted(k for k in self.pending[ns] if k != "since")
            detail = f"stamp {ns} incomplete for {p.input_timeout_s} s (have: {have})"
        self.stops += 1
        self.stopped_for = ns
        self.stop_reason = reason
        self._stop_sent = now
        self.status.set_state("error", f"safe stop: {reason}", max(ns, 0), detail=detail)
        self._command_cb(max(ns, 0), STOP_ACTION)
        if overdue:
            self.commanded = max(self.commanded, ns)
            self._drop_upto(ns)
