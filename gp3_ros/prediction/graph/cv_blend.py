"""A learned blend of the model's most likely trajectory with constant velocity (issue 12).

On a scene it never saw, a model trained on four 2-3 minute pedestrian scenes is worth little
beyond constant velocity in its most likely prediction (docs/predictor.md, "ETH/UCY"). The blend
``w * model + (1 - w) * CV`` hands each agent, and with per-step intercepts each horizon step,
to whichever is likely right:

    w = sigmoid(standardise(features) . a + b)        b: one value, or one per horizon step

with six features per agent (:data:`FEATURES`): the model's own uncertainty at the final step
(three measures), the observed speed and acceleration, and how far the model and constant
velocity disagree at the final step.

With a second set of slopes and intercepts (``a_across``, ``b_across``) the blend weighs the two
parts of the model's departure from constant velocity apart: along the last observed velocity
(the speed profile: people slow down) with ``w``, across it (a turn) with ``w_across``:

    blend = CV + w * along * u + w_across * across * u_perp

where ``u`` is the direction of the last observed velocity. On the ETH/UCY folds the model's
gain over constant velocity lies in the speed profile, and its turns are what an unseen scene
punishes (docs/predictor.md, "Issue 12"). An agent that does not move has no direction: there
``w`` applies to both parts. The parameters are fitted on leave-one-scene-out folds of the
model's own training scenes (``gp3 fit-blend``, :mod:`.blend_fit`), never on its test scene, and
are stored in the checkpoint (key ``cv_blend``); a checkpoint without the key predicts as before.

Pure numpy in the world frame, applied after either inference path (reference or fast), so
every caller of a model (``gp3 eval-predictor``, ``GraphPredictor``, the fit) gets the same
figures. Only the most likely trajectory changes: its sigma, the modes and the samples are the
model's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gp3_ros.core.errors import InputError

#: the blend's inputs, in this order
FEATURES = ("log sigma_T", "log spread_T", "log mode_sigma_T", "speed", "log accel",
            "log disagreement_T")


def features(xy: np.ndarray, cv: np.ndarray, sigma_t: np.ndarray, spread_t: np.ndarray,
             mode_sigma_t: np.ndarray, speed: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """(N, 6) :data:`FEATURES` from the most likely trajectory ``xy`` and constant velocity
    ``cv`` (N, T, 2), the model's total sigma, its modes' spread and its top mode's own sigma
    at the final step, and the observed speed (m/s) and acceleration (m/s^2), all (N,)."""
    dis = np.linalg.norm(xy[:, -1] - cv[:, -1], axis=-1)
    return np.stack([np.log(sigma_t + 1e-3), np.log(spread_t + 1e-3),
                     np.log(mode_sigma_t + 1e-3), speed, np.log(accel + 1e-2),
                     np.log(dis + 1e-2)], axis=1)


def mode_spread(mode_xy: np.ndarray, mode_prob: np.ndarray) -> np.ndarray:
    """(N,) per-axis std of the modes around their p(z|x)-weighted mean at the final step:
    ``mode_xy`` (N, M, T, 2), ``mode_prob`` (N, M) summing to 1."""
    end = mode_xy[:, :, -1]
    mean = (mode_prob[..., None] * end).sum(1)
    return np.sqrt((mode_prob * ((end - mean[:, None]) ** 2).sum(-1) / 2).sum(1))


def observed_motion(node_xy: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray,
                                                             np.ndarray]:
    """Last velocity (N, 2), speed (N,) and acceleration magnitude (N,) from the last three
    history positions ``node_xy`` (N, >= 3, 2) by backward differences (as the baselines)."""
    last = node_xy[:, -3:].astype(np.float64)
    vel = np.diff(last, axis=1) / dt
    return vel[:, 1], np.linalg.norm(vel[:, 1], axis=-1), \
        np.linalg.norm(vel[:, 1] - vel[:, 0], axis=-1) / dt


def constant_velocity(node_xy: np.ndarray, horizon: int, dt: float) -> np.ndarray:
    """(N, T, 2) constant-velocity extrapolation of the last observed velocity."""
    v, _, _ = observed_motion(node_xy, dt)
    k = np.arange(1, horizon + 1)[None, :, None] * dt
    return node_xy[:, -1].astype(np.float64)[:, None] + v[:, None] * k


#: below this observed speed (m/s) an agent has no direction and one weight applies
STILL_SPEED = 1e-6


def track_frame(vel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit direction ``u`` (N, 2) of the last observed velocity ``vel`` (N, 2), +x where the
    agent does not move, its left normal ``perp`` (N, 2), and the mask (N,) of agents that
    move."""
    speed = np.linalg.norm(vel, axis=-1)
    moving = speed > STILL_SPEED
    u = np.where(moving[:, None], vel / np.maximum(speed, STILL_SPEED)[:, None], [1.0, 0.0])
    return u, np.stack([-u[:, 1], u[:, 0]], axis=-1), moving


def combine(xy: np.ndarray, cv: np.ndarray, w: np.ndarray, w_across: np.ndarray | None,
            vel: np.ndarray | None) -> np.ndarray:
    """The blend (N, T, 2) of the model's ``xy`` and constant velocity ``cv`` with weights
    ``w`` (N, 1 or T) and, if given, ``w_across`` on the part across the last velocity ``vel``
    (N, 2); without it ``w`` weighs the whole departure (the isotropic blend)."""
    if w_across is None:
        return w[..., None] * xy + (1.0 - w[..., None]) * cv
    if vel is None:
        raise ValueError("a blend with an across-track weight needs the last velocity")
    u, perp, moving = track_frame(vel)
    dx = xy - cv
    along = (dx * u[:, None]).sum(-1)
    across = (dx * perp[:, None]).sum(-1)
    w, w_across = np.broadcast_arrays(w, w_across)
    w_across = np.where(moving[:, None], w_across, w)
    return cv + (w * along)[..., None] * u[:, None] + (w_across * across)[..., None] * perp[:, None]


@dataclass(frozen=True)
class CVBlend:
    """Fitted parameters: feature ``mean`` / ``std`` (6,), slopes ``a`` (6,), intercepts
    ``b`` (1 or T,); optionally ``a_across`` / ``b_across`` (the same shapes) for the part of
    the departure across the last velocity."""

    mean: tuple[float, ...]
    std: tuple[float, ...]
    a: tuple[float, ...]
    b: tuple[float, ...]
    a_across: tuple[float, ...] | None = None
    b_across: tuple[float, ...] | None = None

    @classmethod
    def from_dict(cls, d, where: str, horizon: int | None = None) -> "CVBlend":
        """Validated from a plain dict (a checkpoint's ``cv_blend``, a fit's result); errors
        name ``where``, the field and the value."""
        if not isinstance(d, dict):
            raise InputError(f"{where}: cv_blend = {d!r} must be a mapping")
        if "features" in d and list(d["features"]) != list(FEATURES):
            raise InputError(f"{where}: cv_blend.features = {d['features']!r} must be "
                             f"{list(FEATURES)}")
        keys = ["mean", "std", "a", "b"]
        across = [k for k in ("a_across", "b_across") if d.get(k) is not None]
        if len(across) == 1:
            other = ({"a_across", "b_across"} - set(across)).pop()
            raise InputError(f"{where}: cv_blend.{across[0]} is given without cv_blend.{other}")
        keys += across
        vals = {}
        for key in keys:
            if key not in d:
                raise InputError(f"{where}: cv_blend.{key} is missing")
            v = d[key]
            v = [v] if isinstance(v, (int, float)) else v
            try:
                arr = [float(x) for x in v]
            except (TypeError, ValueError):
                raise InputError(f"{where}: cv_blend.{key} = {d[key]!r} must be numbers") \
                    from None
            if not all(math.isfinite(x) for x in arr):
                raise InputError(f"{where}: cv_blend.{key} = {d[key]!r} must be finite")
            vals[key] = tuple(arr)
        for key in ("mean", "std", "a") + (("a_across",) if across else ()):
            if len(vals[key]) != len(FEATURES):
                raise InputError(f"{where}: cv_blend.{key} has {len(vals[key])} values, "
                                 f"one per feature ({len(FEATURES)}) expected")
        if min(vals["std"]) <= 0:
            raise InputError(f"{where}: cv_blend.std = {d['std']!r} must be > 0")
        for key in ("b",) + (("b_across",) if across else ()):
            nb = len(vals[key])
            if nb != 1 and (horizon is None or nb != horizon):
                raise InputError(f"{where}: cv_blend.{key} has {nb} values: 1, or one per "
                                 f"horizon step ({horizon}) expected")
        return cls(**vals)

    def to_dict(self) -> dict:
        d = {"features": list(FEATURES), "mean": list(self.mean), "std": list(self.std),
             "a": list(self.a), "b": list(self.b)}
        if self.a_across is not None:
            d.update(a_across=list(self.a_across), b_across=list(self.b_across))
        return d

    def weight(self, feats: np.ndarray) -> np.ndarray:
        """(N, 1) or (N, T) weight on the model for features (N, 6) (along the last velocity
        where the blend has an ``across`` part)."""
        return self._sigmoid(feats, self.a, self.b)

    def weight_across(self, feats: np.ndarray) -> np.ndarray | None:
        """(N, 1) or (N, T) weight on the model's part across the last velocity, or None
        (an isotropic blend)."""
        if self.a_across is None:
            return None
        return self._sigmoid(feats, self.a_across, self.b_across)

    def _sigmoid(self, feats: np.ndarray, a, b) -> np.ndarray:
        f = (feats - np.asarray(self.mean)) / np.asarray(self.std)
        z = (f @ np.asarray(a))[:, None] + np.asarray(b)[None, :]
        return 1.0 / (1.0 + np.exp(-z))

    def blend(self, xy: np.ndarray, cv: np.ndarray, feats: np.ndarray,
              vel: np.ndarray | None) -> np.ndarray:
        """(N, T, 2) blend of ``xy`` and ``cv`` for features (N, 6) and last velocity (N, 2)."""
        return combine(xy, cv, self.weight(feats), self.weight_across(feats), vel)

    def apply(self, xy: np.ndarray, sigma: np.ndarray, mode_xy: np.ndarray,
              mode_sigma: np.ndarray, mode_prob: np.ndarray, node_xy: np.ndarray,
              dt: float, node_valid: np.ndarray | None = None) -> np.ndarray:
        """The blended most likely trajectory (N, T, 2), world frame, from a model's outputs
        (``xy`` (N, T, 2), ``sigma`` (N, T), ``mode_xy`` (N, M, T, 2), ``mode_sigma``
        (N, M, T), ``mode_prob`` (N, M)) and the targets' history ``node_xy`` (N, H, 2) with
        its ``node_valid`` mask (N, H; None: all observed). The last two positions must be
        observed; with only two, the acceleration counts as 0."""
        if len(xy) == 0:
            return xy
        cv = constant_velocity(node_xy, xy.shape[1], dt)
        vel, speed, accel = observed_motion(node_xy, dt)
        if node_valid is not None:
            accel = np.where(node_valid[:, -3], accel, 0.0)
        prob = mode_prob / mode_prob.sum(1, keepdims=True)
        f = features(xy, cv, sigma[:, -1], mode_spread(mode_xy, prob), mode_sigma[:, 0, -1],
                     speed, accel)
        return self.blend(xy, cv, f, vel)
