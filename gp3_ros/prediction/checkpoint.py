"""Safe predictor checkpoints: plain data only, loaded with ``torch.load(weights_only=True)``.

A checkpoint is ``torch.save`` of a dict of tensors and plain Python types::

    {"format_version": 1, "kind": "gp3_ros.predictor", "class": "vehicle" | "pedestrian",
     "config": {...ModelConfig as a plain dict...}, "state_dict": {name: tensor},
     "meta": {...training metadata: steps, data, seed, validation metrics...},
     # optional: a fitted blend of the most likely trajectory with constant velocity
     "cv_blend": {"features": [...], "mean": [...], "std": [...], "a": [...], "b": [...]},
     # resumable training checkpoints only:
     "optimizer": {...}, "train_state": {...}}

Loading never unpickles arbitrary objects (``weights_only=True`` refuses them) and validates the
format version, the config (unknown keys / bad values via the typed config) and every
state_dict shape against a freshly built model; anything wrong is an :class:`InputError` naming
the file and the problem. The mechanics are shared with the policy: :mod:`gp3_ros.core.checkpoint`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gp3_ros.core.checkpoint import check_state_dict, read_checked, save_atomic
from gp3_ros.core.config import from_dict, to_dict
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.prediction.graph.config import CLASS_BY_NAME, ModelConfig
from gp3_ros.prediction.graph.cv_blend import CVBlend
from gp3_ros.prediction.graph.model import GraphTrajectron

FORMAT_VERSION = 1
KIND = "gp3_ros.predictor"
WHAT = "predictor checkpoint"


def save_checkpoint(path: str | Path, agent_class: str, config: ModelConfig, model,
                    meta: dict[str, Any] | None = None,
                    extra: dict[str, Any] | None = None) -> None:
    """Write atomically (:func:`gp3_ros.core.files.write_atomic`)."""
    obj = {"format_version": FORMAT_VERSION, "kind": KIND, "class": agent_class,
           "config": to_dict(config),
           "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
           "meta": dict(meta or {})}
    if extra:
        obj.update(extra)
    save_atomic(path, obj)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw dict, loaded safely, with its header checked (no model built)."""
    obj = read_checked(path, KIND, FORMAT_VERSION, WHAT)
    if obj.get("class") not in CLASS_BY_NAME:
        raise InputError(f"{WHAT} {path}: class = {obj.get('class')!r} must be one "
                         f"of {sorted(CLASS_BY_NAME)}")
    return obj


def load_checkpoint(path: str | Path):
    """Build the model from a checkpoint: returns ``(model, ModelConfig, class name, raw dict)``."""
    obj = read_checkpoint(path)
    try:
        cfg = from_dict(ModelConfig, obj["config"], "config")
    except ConfigError as e:
        raise InputError(f"{WHAT} {path}: bad config: {e}") from None
    model = GraphTrajectron(cfg)
    check_state_dict(model, obj["state_dict"], path, WHAT)
    model.load_state_dict(obj["state_dict"])
    if obj.get("cv_blend") is not None:
        model.cv_blend = CVBlend.from_dict(obj["cv_blend"], f"{WHAT} {path}", cfg.horizon)
    model.eval()
    return model, cfg, obj["class"], obj


def save_with_cv_blend(src: str | Path, dst: str | Path, blend: dict,
                       note: dict[str, Any]) -> None:
    """Copy the checkpoint ``src`` to ``dst`` with a fitted constant-velocity blend
    (:mod:`.graph.cv_blend`, validated here) and ``note`` (how it was fitted) in its meta;
    the weights and config are ``src``'s. ``src``'s own blend, if any, is replaced."""
    obj = read_checkpoint(src)
    horizon = obj.get("config", {}).get("horizon")
    obj["cv_blend"] = CVBlend.from_dict(blend, f"blend for {src}", horizon).to_dict()
    obj["meta"] = {**obj.get("meta", {}), "cv_blend": note}
    obj.pop("optimizer", None)
    obj.pop("train_state", None)
    save_atomic(dst, obj)
