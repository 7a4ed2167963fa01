"""Safe predictor checkpoints: plain data only, loaded with ``torch.load(weights_only=True)``.

A checkpoint is ``torch.save`` of a dict of tensors and plain Python types::

    {"format_version": 1, "kind": "gp3_ros.predictor", "class": "vehicle" | "pedestrian",
     "config": {...ModelConfig as a plain dict...}, "state_dict": {name: tensor},
     "meta": {...training metadata: steps, data, seed, validation metrics...},
     # resumable training checkpoints only:
     "optimizer": {...}, "train_state": {...}}

Loading never unpickles arbitrary objects (``weights_only=True`` refuses them) and validates the
format version, the config (unknown keys / bad values via the typed config) and every
state_dict shape against a freshly built model; anything wrong is an :class:`InputError` naming
the file and the problem.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Any

from gp3_ros.core.config import from_dict, to_dict
from gp3_ros.core.errors import ConfigError, InputError
from gp3_ros.prediction.graph import CLASS_BY_NAME, ModelConfig

FORMAT_VERSION = 1
KIND = "gp3_ros.predictor"


def save_checkpoint(path: str | Path, agent_class: str, config: ModelConfig, model,
                    meta: dict[str, Any] | None = None,
                    extra: dict[str, Any] | None = None) -> None:
    """Write atomically (temp file in the same directory, then ``os.replace``)."""
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    obj = {"format_version": FORMAT_VERSION, "kind": KIND, "class": agent_class,
           "config": to_dict(config),
           "state_dict": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
           "meta": dict(meta or {})}
    if extra:
        obj.update(extra)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    os.close(fd)
    try:
        torch.save(obj, tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a shipped model must be readable by all
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The raw dict, loaded safely, with its header checked (no model built)."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise InputError(f"predictor checkpoint {path} does not exist")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickler failure means "not a checkpoint"
        if isinstance(e, pickle.UnpicklingError) and "weights_only" in str(e):
            raise InputError(f"predictor checkpoint {path}: holds objects other than tensors "
                             "and plain data; refused (weights_only)") from None
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputError(f"predictor checkpoint {path}: not a valid checkpoint ({msg[:160]})"
                         ) from None
    if not isinstance(obj, dict) or obj.get("kind") != KIND:
        raise InputError(f"predictor checkpoint {path}: not a gp3_ros predictor checkpoint")
    if obj.get("format_version") != FORMAT_VERSION:
        raise InputError(f"predictor checkpoint {path}: format_version = "
                         f"{obj.get('format_version')!r}, expected {FORMAT_VERSION}")
    if obj.get("class") not in CLASS_BY_NAME:
        raise InputError(f"predictor checkpoint {path}: class = {obj.get('class')!r} must be one "
                         f"of {sorted(CLASS_BY_NAME)}")
    for key in ("config", "state_dict", "meta"):
        if not isinstance(obj.get(key), dict):
            raise InputError(f"predictor checkpoint {path}: {key} missing or not a mapping")
    return obj


def load_checkpoint(path: str | Path):
    """Build the model from a checkpoint: returns ``(model, ModelConfig, class name, raw dict)``."""
    import torch

    from gp3_ros.prediction.graph.model import GraphTrajectron

    obj = read_checkpoint(path)
    try:
        cfg = from_dict(ModelConfig, obj["config"], "config")
    except ConfigError as e:
        raise InputError(f"predictor checkpoint {path}: bad config: {e}") from None
    model = GraphTrajectron(cfg)
    expected = model.state_dict()
    sd = obj["state_dict"]
    missing = sorted(set(expected) - set(sd))
    unexpected = sorted(set(sd) - set(expected))
    if missing or unexpected:
        what = f"missing {missing[0]!r}" if missing else f"unexpected {unexpected[0]!r}"
        raise InputError(f"predictor checkpoint {path}: state_dict {what}")
    for k, v in expected.items():
        t = sd[k]
        if not isinstance(t, torch.Tensor) or tuple(t.shape) != tuple(v.shape):
            shape = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
            raise InputError(f"predictor checkpoint {path}: state_dict[{k!r}] has shape "
                             f"{shape}, expected {tuple(v.shape)}")
    model.load_state_dict(sd)
    model.eval()
    return model, cfg, obj["class"], obj
