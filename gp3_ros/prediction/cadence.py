"""Prediction cadence: predict every ``every_steps`` steps, interpolate in between.

The predictor's inputs are sampled every 0.4 s (4 steps), so predicting every 0.1 s step spends
four times the compute on inputs that changed by one sample at most. With ``every_steps = 4``
(``prediction.every_steps`` in config/observation.yaml) a prediction is made on the steps where
the track history takes a new sample (steps 0, 4, 8, ... since the episode's reset); in between,
the last prediction, made at ``t_p``, is reused: O_f at ``t = t_p + j * 0.1 s`` draws, for horizon
step ``k`` (``t + k * 0.4 s``), that prediction's trajectory linearly interpolated in time at
``j * 0.1 + k * 0.4 s`` after ``t_p`` (its time-0 point: each agent's position at ``t_p``,
``PredictedTrajectories.origin_xy``). Sigmas are interpolated the same way (time 0 has the first
step's sigma). Agents first seen after ``t_p`` get no future mask until the next prediction; agents
gone since ``t_p`` keep theirs until then. ``prediction.lag_steps`` (default 0) counts back from
the step before choosing ``t_p`` (:func:`prediction_step_for`): with 1, a prediction step draws
the previous prediction advanced 0.4 s, so the stack predicts off the command's critical path.

The observation builder and the ROS ``future_mask_node`` (predictions at 2.5 Hz, odometry at
10 Hz) both call :func:`advance_predictions`, so they draw the same O_f bit for bit. The elapsed
time is rounded to whole milliseconds first, so that ``t - t_p`` computed from float world times or
from ROS stamps (integer nanoseconds) gives the same interpolation weights.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.prediction.interface import PredictedTrajectories


def check_cadence(every_steps: int, steps_rendered: int, horizon: int, step_s: float = 0.1,
                  dt: float = 0.4, lag_steps: int = 0) -> None:
    """Refuse a cadence whose interpolation would need times past the predicted horizon."""
    need = (every_steps - 1 + lag_steps) * step_s + steps_rendered * dt
    if need > horizon * dt + 1e-9:
        raise ConfigError(f"prediction.every_steps = {every_steps}"
                          + (f", lag_steps = {lag_steps}" if lag_steps else "")
                          + f": O_f would need the prediction {need:.1f} s ahead, past its "
                          f"horizon {horizon * dt:.1f} s ({horizon} x {dt:g} s)")


def prediction_step_for(step: int, every_steps: int, lag_steps: int = 0) -> int:
    """Which prediction applies now: the step (counted from the episode's reset) whose fresh
    prediction O_f of ``step`` draws, advanced to ``step``.

    The newest step of the cadence at or before ``step - lag_steps``; the episode's first steps
    (``step < lag_steps``) use step 0's. ``lag_steps = 0`` is the builder's cadence (a prediction
    step draws its own fresh prediction); ``lag_steps = 1`` lets a prediction step draw the
    previous prediction advanced by ``every_steps`` steps, so that a prediction is made while the
    step it was made for is planned, off the command's critical path (the horizon must allow it:
    :func:`check_cadence`). The observation builder, the future-mask node and the planner's
    fallback all ask this one function."""
    return every_steps * (max(step - lag_steps, 0) // every_steps)


def advance_predictions(pred: PredictedTrajectories, elapsed_s: float,
                        steps: int) -> PredictedTrajectories:
    """``pred`` (made ``elapsed_s`` ago) as predictions made now: ``steps`` steps of ``pred.dt``.

    ``elapsed_s == 0`` returns ``pred`` itself (no arithmetic: bit-for-bit the prediction).
    """
    ms = int(round(float(elapsed_s) * 1000.0))
    if ms < 0:
        raise InputError(f"prediction made {-ms} ms in the future of the observation")
    if ms == 0:
        return pred
    if pred.origin_xy is None:
        raise InputError("PredictedTrajectories.origin_xy is needed to interpolate predictions")
    dt_ms = int(round(pred.dt * 1000.0))
    tau = ms + dt_ms * np.arange(1, steps + 1)  # ms after t_p, one per rendered step
    if tau[-1] > dt_ms * pred.horizon:
        raise InputError(f"prediction of {pred.horizon} x {pred.dt:g} s used {ms} ms later for "
                         f"{steps} steps: past its horizon")
    i0 = tau // dt_ms  # index into [origin, step 1, ..., step T]
    frac = (tau % dt_ms) / dt_ms
    i1 = np.minimum(i0 + 1, pred.horizon)
    w1 = frac[None, :, None]
    w0 = 1.0 - w1

    def lerp_xy(origin: np.ndarray, xy: np.ndarray) -> np.ndarray:
        origin = np.broadcast_to(origin[..., None, :], xy.shape[:-2] + (1, 2))
        full = np.concatenate([origin, xy], axis=-2)  # (..., T+1, 2)
        return w0 * full[..., i0, :] + w1 * full[..., i1, :]

    def lerp_sigma(sig: np.ndarray) -> np.ndarray:
        full = np.concatenate([sig[..., :1], sig], axis=-1)  # time 0: the first step's sigma
        return w0[..., 0] * full[..., i0] + w1[..., 0] * full[..., i1]

    mode_xy = mode_sigma = None
    if pred.mode_xy is not None:
        mode_xy = lerp_xy(pred.origin_xy[:, None, :], pred.mode_xy[:, :, :pred.horizon])
        if pred.mode_sigma is not None:
            mode_sigma = lerp_sigma(pred.mode_sigma[:, :, :pred.horizon])
    return PredictedTrajectories(pred.ids, pred.agent_class, lerp_xy(pred.origin_xy, pred.xy),
                                 lerp_sigma(pred.sigma), pred.dt, mode_xy, mode_sigma,
                                 pred.mode_prob, pred.origin_xy)


def is_prediction_step(step: int, every_steps: int) -> bool:
    """True on the steps (counted from the episode's reset, 0 first) that predict afresh."""
    return prediction_step_for(step, every_steps) == step


class PredictionScheduler:
    """Decides when to predict, for a caller that draws O_f itself (the observation builder):
    a fresh prediction on the steps of the cadence (and on the first asked after a reset), and
    O_f drawn from the prediction :func:`prediction_step_for` names (with ``lag_steps``) advanced
    to now (:func:`advance_predictions`); ``lag_steps = 0``: a prediction step draws its own."""

    def __init__(self, every_steps: int, steps_rendered: int, step_s: float = 0.1,
                 lag_steps: int = 0) -> None:
        self.every_steps, self.steps_rendered, self.step_s = every_steps, steps_rendered, step_s
        self.lag_steps = int(lag_steps)
        self.last: tuple[int, PredictedTrajectories] | None = None  # (step made at, prediction)
        self._made: dict[int, PredictedTrajectories] = {}  # step -> fresh prediction made then

    def reset(self) -> None:
        """A new episode: forget the predictions."""
        self.last = None
        self._made.clear()

    def prediction_for(self, step: int,
                       predict: Callable[[], PredictedTrajectories]) -> PredictedTrajectories:
        """What O_f draws at ``step`` (steps since the reset); ``predict()`` makes a fresh one."""
        every = self.every_steps
        if not self._made or (step not in self._made and prediction_step_for(step, every) == step):
            self.last = (step, predict())
            self._made[step] = self.last[1]
        use = prediction_step_for(step, every, self.lag_steps)
        if use not in self._made:  # first asked after the reset, past that step
            use = max(k for k in self._made if k <= step)
        for old in [k for k in self._made if k < use]:
            del self._made[old]
        return advance_predictions(self._made[use], (step - use) * self.step_s,
                                   self.steps_rendered)
