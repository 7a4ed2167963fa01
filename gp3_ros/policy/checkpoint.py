"""Policy checkpoints (safe loading in :mod:`gp3_ros.core.checkpoint`) and :func:`load_policy`.

Format (``kind = "gp3_ros.policy"``)::

    {"format_version": 1, "kind": "gp3_ros.policy", "config": PolicyConfig dict,
     "input_shape": [C, H, W], "prediction": "graph" | "cv" | "none",
     "observation_config": ObservationConfig dict, "state_dict": {...}, "meta": {...}}

Training checkpoints add ``"optimizer"`` and ``"train_state"`` (see gp3_ros.training); the shipped
models are the same format without them (a few MB).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from gp3_ros.core.checkpoint import check_state_dict, read_checked, save_atomic
from gp3_ros.core.config import from_dict, to_dict
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.core.paths import share_dir
from gp3_ros.policy.config import PolicyConfig
from gp3_ros.policy.layout import network_layout
from gp3_ros.prediction.routing import PREDICTION_MODES

FORMAT_VERSION = 1
KIND = "gp3_ros.policy"
WHAT = "policy checkpoint"
#: shipped model name -> file under models/policy/
SHIPPED_POLICIES = {"gp3": "gp3.pt", "gp3-no-prediction": "gp3-no-prediction.pt",
                    "gp3-cv": "gp3-cv.pt", "imitation": "imitation.pt"}


def policy_path(name: str) -> Path:
    if name not in SHIPPED_POLICIES:
        raise InputError(f"policy {name!r} is not a shipped model (known: "
                         f"{', '.join(SHIPPED_POLICIES)})")
    return share_dir() / "models" / "policy" / SHIPPED_POLICIES[name]


def save_policy(path: str | Path, model, prediction: str, observation_config,
                meta: dict[str, Any] | None = None, extra: dict[str, Any] | None = None) -> None:
    """Write a policy checkpoint atomically (``extra``: optimizer / train_state for resuming)."""
    if prediction not in PREDICTION_MODES:
        raise InputError(f"prediction = {prediction!r} must be one of {PREDICTION_MODES}")
    obj = {"format_version": FORMAT_VERSION, "kind": KIND, "config": to_dict(model.cfg),
           "input_shape": list(model.input_shape), "prediction": prediction,
           "observation_config": to_dict(observation_config),
           "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
           "meta": dict(meta or {})}
    if extra:
        obj.update(extra)
    save_atomic(path, obj)


def read_policy(path: str | Path) -> dict[str, Any]:
    obj = read_checked(path, KIND, FORMAT_VERSION, WHAT,
                       required=("config", "state_dict", "meta", "observation_config"))
    if obj.get("prediction") not in PREDICTION_MODES:
        raise InputError(f"{WHAT} {path}: prediction = {obj.get('prediction')!r} must be one of "
                         f"{PREDICTION_MODES}")
    shape = obj.get("input_shape")
    if not (isinstance(shape, list) and len(shape) == 3 and all(isinstance(v, int) and v > 0
                                                                 for v in shape)):
        raise InputError(f"{WHAT} {path}: input_shape = {shape!r} must be [C, H, W]")
    return obj


def build_policy(obj: dict[str, Any], path: str | Path):
    """(GP3NetPolicy with the checkpoint's weights, PolicyConfig, ObservationConfig)."""
    # torch, networkx, gymnasium (via gp3_ros.observation): loaded on first use, not at import
    from gp3_ros.observation.builder import ObservationConfig
    from gp3_ros.policy.network import GP3NetPolicy

    raw = obj["config"]
    if isinstance(raw, dict):  # checkpoints from before the option saw the previous action
        raw = {"previous_action_input": True, **raw}
    try:
        cfg = from_dict(PolicyConfig, raw, "config")
        ocfg = from_dict(ObservationConfig, obj["observation_config"], "observation_config")
    except ConfigError as e:
        raise InputError(f"{WHAT} {path}: bad config: {e}") from None
    model = GP3NetPolicy(cfg, *obj["input_shape"])
    check_state_dict(model, obj["state_dict"], path, WHAT)
    model.load_state_dict(obj["state_dict"])
    model.eval()
    return model, cfg, ocfg


@dataclasses.dataclass
class LoadedPolicy:
    """A ready-to-drive policy: the model, what O_f it expects and the observation it was
    trained on. :meth:`act` is a pure function of its inputs (deterministic, no state)."""

    model: Any
    prediction: str
    observation_config: Any
    path: Path
    meta: dict

    def act(self, bev: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        """Deterministic [acc, steer] (float64, (2,)) for one observation."""
        # torch: loaded on first use, not when this module is imported
        import torch

        c, h, w = self.model.input_shape
        bev = np.asarray(bev)
        meas = np.asarray(measurements, np.float32)
        if bev.shape != (c, h, w) or bev.dtype != np.uint8:
            raise InputError(f"policy input bev has shape {bev.shape} {bev.dtype}, expected "
                             f"({c}, {h}, {w}) uint8")
        if meas.shape != (5,) or not np.isfinite(meas).all():
            raise InputError(f"policy input measurements = {meas!r} must be 5 finite values")
        with torch.inference_mode():
            dist, _ = self.model(torch.from_numpy(network_layout(bev)[None]),
                                 torch.from_numpy(meas[None]))
            return dist.mode()[0].double().numpy()


def load_policy(name_or_path: str | Path) -> LoadedPolicy:
    """A shipped model by name (``gp3``, ``gp3-no-prediction``, ``gp3-cv``, ``imitation``) or a
    checkpoint path; one-line InputError when it is missing or unreadable."""
    s = str(name_or_path)
    path = policy_path(s) if s in SHIPPED_POLICIES else Path(s)
    if s in SHIPPED_POLICIES and not path.is_file():
        raise InputError(f"the shipped model {s!r} is not installed ({path} does not exist)")
    obj = read_policy(path)
    model, _, ocfg = build_policy(obj, path)
    return LoadedPolicy(model, obj["prediction"], ocfg, Path(path), dict(obj["meta"]))
