"""Safe model checkpoints for every model of the project (predictor, policy).

A checkpoint is ``torch.save`` of a dict of tensors and plain Python types with a header::

    {"format_version": int, "kind": "gp3_ros.<model>", "config": {...}, "state_dict": {...},
     "meta": {...}, ...}

Loading uses ``torch.load(weights_only=True)``, so no code from the file is ever run (objects other
than tensors and plain data are refused), then checks the kind, the format version and, against a
freshly built model, every state_dict key and shape. Every failure is one
:class:`~gp3_ros.core.errors.InputError` line naming the file and the problem. Writes are atomic
(:func:`gp3_ros.core.files.write_atomic`), so an interrupted save never leaves a
half-written checkpoint behind.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

from gp3_ros.core.errors import InputError
from gp3_ros.core.files import write_atomic


def save_atomic(path: str | Path, obj: dict[str, Any]) -> None:
    """``torch.save(obj)`` to ``path`` atomically, readable by all (a shipped model)."""
    import torch  # heavy: core modules stay importable without it

    write_atomic(path, lambda f: torch.save(obj, f), mode=0o644)


def read_checked(path: str | Path, kind: str, format_version: int, what: str,
                 required: tuple[str, ...] = ("config", "state_dict", "meta")) -> dict[str, Any]:
    """The raw dict of a checkpoint, loaded safely, with its header checked (no model built).

    ``what`` names the file in messages, e.g. ``"policy checkpoint"``."""
    import torch  # heavy: core modules stay importable without it

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{what} {path} does not exist")
    if not zipfile.is_zipfile(path):  # torch.save writes a zip archive
        raise InputError(f"{what} {path}: not a valid checkpoint (not a torch.save archive)")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickler failure means "not a checkpoint"
        if isinstance(e, pickle.UnpicklingError) and "weights_only" in str(e):
            raise InputError(f"{what} {path}: holds objects other than tensors and plain data; "
                             "refused (weights_only)") from None
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise InputError(f"{what} {path}: not a valid checkpoint ({msg[:160]})") from None
    if not isinstance(obj, dict) or obj.get("kind") != kind:
        found = obj.get("kind") if isinstance(obj, dict) else type(obj).__name__
        raise InputError(f"{what} {path}: kind = {found!r}, expected {kind!r}")
    if obj.get("format_version") != format_version:
        raise InputError(f"{what} {path}: format_version = {obj.get('format_version')!r}, "
                         f"expected {format_version}")
    for key in required:
        if not isinstance(obj.get(key), dict):
            raise InputError(f"{what} {path}: {key} missing or not a mapping")
    return obj


def check_state_dict(model, state_dict: dict[str, Any], path: str | Path, what: str,
                     key: str = "state_dict") -> None:
    """Every key and shape of ``state_dict`` matches ``model``'s (else one InputError line)."""
    import torch  # heavy: core modules stay importable without it

    expected = model.state_dict()
    missing = sorted(set(expected) - set(state_dict))
    unexpected = sorted(set(state_dict) - set(expected))
    if missing or unexpected:
        which = f"missing {missing[0]!r}" if missing else f"unexpected {unexpected[0]!r}"
        raise InputError(f"{what} {path}: {key} {which}")
    for k, v in expected.items():
        t = state_dict[k]
        if not isinstance(t, torch.Tensor) or tuple(t.shape) != tuple(v.shape):
            shape = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
            raise InputError(f"{what} {path}: {key}[{k!r}] has shape {shape}, expected "
                             f"{tuple(v.shape)}")
