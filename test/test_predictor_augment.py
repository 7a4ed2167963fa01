"""Training augmentation of the graph predictor: rotation, scale and mirror of each window."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gp3_ros.prediction.graph import TrainConfig
from gp3_ros.prediction.graph.training import augment_batch, rotate_batch


def _batch(n: int = 64, seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    node = torch.randn(n, 15, 2, generator=g).cumsum(1) + 30.0
    nb = node[:, None, :8] + torch.randn(n, 3, 8, 2, generator=g) * 2
    valid = torch.rand(n, 3, 8, generator=g) > 0.3
    nb = nb * valid[..., None]
    return {"node_xy": node[:, :8].clone(), "fut_xy": node[:, 8:].clone(), "nb_xy": nb,
            "nb_valid": valid, "node_valid": torch.ones(n, 8, dtype=torch.bool),
            "nb_class": torch.ones(n, 3, dtype=torch.long)}


def test_rotation_only_draws_the_batches_of_before():
    """Without scale and mirror, augment_batch is the former rotation: same draws, same
    result (runs of old configurations are reproduced)."""
    b = _batch()
    tc = TrainConfig()
    assert tc.augment_scale == 1.0 and not tc.augment_mirror and tc.augment_rotation
    got = augment_batch(tc, b, np.random.default_rng([3, 7]))
    rng = np.random.default_rng([3, 7])
    ref = rotate_batch(b, torch.from_numpy(rng.uniform(-math.pi, math.pi, 64)).float())
    for k in ("node_xy", "fut_xy", "nb_xy"):
        assert torch.equal(got[k], ref[k]), k
    off = augment_batch(TrainConfig(augment_rotation=False), b, np.random.default_rng(0))
    assert off is b


def test_scale_and_mirror_about_the_target():
    b = _batch()
    tc = TrainConfig(augment_rotation=False, augment_scale=1.5, augment_mirror=True)
    out = augment_batch(tc, b, np.random.default_rng(1))
    o = b["node_xy"][:, -1:]
    assert torch.allclose(out["node_xy"][:, -1], b["node_xy"][:, -1])  # the target stays
    d0 = (b["fut_xy"] - o).norm(dim=-1)
    d1 = (out["fut_xy"] - o).norm(dim=-1)
    s = d1 / d0  # one factor per window, for the future and the neighbours alike
    assert torch.allclose(s, s[:, :1].expand_as(s), rtol=1e-4)
    s = s[:, 0]
    assert float(s.min()) >= 1 / 1.5 - 1e-5 and float(s.max()) <= 1.5 + 1e-5
    assert float(s.max() / s.min()) > 1.5  # the factors vary
    dn = (out["nb_xy"] - o[:, None]).norm(dim=-1)[b["nb_valid"]]
    assert torch.allclose(dn, ((b["nb_xy"] - o[:, None]).norm(dim=-1) * s[:, None, None])[
        b["nb_valid"]], rtol=1e-4, atol=1e-4)
    assert torch.all(out["nb_xy"][~b["nb_valid"]] == 0)  # invalid steps stay zero

    def turn(x):  # sign of the turn between the last history and the first future step
        a, c = x["node_xy"][:, -1] - x["node_xy"][:, -2], x["fut_xy"][:, 0] - x["node_xy"][:, -1]
        return torch.sign(a[:, 0] * c[:, 1] - a[:, 1] * c[:, 0])

    flipped = (turn(out) != turn(b)).float().mean()
    assert 0.25 < float(flipped) < 0.75  # about half mirrored


def test_augment_scale_below_one_is_a_config_error(tmp_path):
    from gp3_ros.core.errors import ConfigError
    from gp3_ros.prediction.graph import load_predictor_config

    p = tmp_path / "p.yaml"
    p.write_text("pedestrian:\n  train:\n    augment_scale: 0.5\n")
    with pytest.raises(ConfigError, match="augment_scale"):
        load_predictor_config(p)
