"""Trajectron++'s KDE NLL in the predictor evaluation (issue 12)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gp3_ros.core.state import PEDESTRIAN
from gp3_ros.prediction import datasets as D
from gp3_ros.prediction.graph import ModelConfig
from gp3_ros.prediction.graph.evaluation import evaluate, kde_nll
from gp3_ros.prediction.graph.model import GraphTrajectron


def test_kde_nll_equals_a_hand_computed_case():
    # three samples at one step; Scott's factor for n = 3, d = 2 is 3^(-1/6)
    s = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    gt = np.array([0.5, 0.25])
    # unbiased covariance by hand: mean (1/3, 1/3); var_x = var_y = 1/3, cov_xy = -1/6
    cov = np.array([[1 / 3, -1 / 6], [-1 / 6, 1 / 3]]) * 3 ** (-1 / 3)
    inv = np.linalg.inv(cov)
    dens = sum(math.exp(-0.5 * (gt - x) @ inv @ (gt - x)) for x in s) / 3
    dens /= 2 * math.pi * math.sqrt(np.linalg.det(cov))
    got = kde_nll(s[None, :, None], gt[None, None])
    assert got.shape == (1, 1)
    assert got[0, 0] == pytest.approx(-math.log(dens), rel=1e-12)


def test_kde_nll_per_step_clip_and_degenerate_samples():
    rng = np.random.default_rng(0)
    s = rng.standard_normal((2, 500, 3, 2))
    gt = np.zeros((2, 3, 2))
    gt[1, 2] = [100.0, 0.0]  # far outside: the log-density is clipped at -20
    s[0, :, 1] = 0.5  # every sample equal: singular covariance -> the bound
    out = kde_nll(s, gt)
    assert out.shape == (2, 3)
    assert out[1, 2] == 20.0 and out[0, 1] == 20.0
    assert np.all(out[:, 0] < 5)
    with pytest.raises(ValueError):
        kde_nll(s[:, :1], gt)


def test_kde_nll_of_a_gaussian_is_its_smoothed_analytic_nll():
    # N samples of N(mu, s^2 I): the KDE tends to N(mu, s^2 (1 + f^2) I), f^2 = N^(-1/3)
    rng = np.random.default_rng(1)
    n, sig = 4000, 0.7
    mu = rng.uniform(-3, 3, (200, 1, 2))
    s = mu[:, None] + sig * rng.standard_normal((200, n, 1, 2))
    gt = mu + sig * rng.standard_normal((200, 1, 2))
    v = sig ** 2 * (1 + n ** (-1 / 3))
    ref = np.log(2 * math.pi * v) + ((gt - mu) ** 2).sum(-1) / (2 * v)
    got = kde_nll(s, gt)
    assert abs(got.mean() - ref.mean()) < 0.03


def _windows():
    rng = np.random.default_rng(0)
    rows = []
    for a in range(6):
        v = rng.uniform(0.5, 1.5, 2)
        rows += [(k, a, float(v[0] * 0.4 * k + a + 0.02 * rng.standard_normal()),
                  float(v[1] * 0.4 * k)) for k in range(25)]
    r = np.asarray(rows)
    g = D.grid_from_rows(r[:, 0], r[:, 1].astype(np.int64), r[:, 2:4],
                         np.full(len(r), PEDESTRIAN, np.uint8))
    return D.extract_windows(g, 8, 7, 3.0, 4, PEDESTRIAN, [PEDESTRIAN])


@pytest.mark.slow
def test_evaluate_reports_kde_nll_for_model_and_baselines():
    ws = _windows()
    cfg = ModelConfig(neighbour_classes=["pedestrian"], edge_radius=3.0, node_hidden=8,
                      edge_hidden=4, decoder_hidden=16, gmm_components=3, latent_values=5,
                      pz_hidden=8, attention_hidden=4, future_hidden=8)
    torch.manual_seed(0)
    model = GraphTrajectron(cfg).eval()
    rep = evaluate(model, ws, kde_samples=300)
    for k in ("model", "constant_velocity", "constant_acceleration"):
        r = rep[k]
        assert np.isfinite(r["kde_nll"]) and len(r["per_step"]["kde_nll"]) == 7
        assert r["kde_nll"] == pytest.approx(np.mean(r["per_step"]["kde_nll"]))
    # CV with its own sigma model (0.3 + 0.6 t): the KDE of its Gaussian is near its analytic NLL
    cv = rep["constant_velocity"]
    assert abs(cv["kde_nll"] - cv["nll"]) < 0.3
    # the same seed gives the same figures; off by default
    assert evaluate(model, ws, kde_samples=300)["model"]["kde_nll"] == rep["model"]["kde_nll"]
    off = evaluate(model, ws)
    assert "kde_nll" not in off["model"]
    # the KDE draws from its own random streams: best-of-20 is the same with or without it
    for k in ("model", "constant_velocity"):
        assert off[k]["min_ade_20"] == rep[k]["min_ade_20"]
        assert off[k]["min_fde_20"] == rep[k]["min_fde_20"]


@pytest.mark.slow
def test_sampling_given_latents_matches_the_models_sampler():
    """The KDE's sampler (all z decoded once, components by inverse CDF) draws from the same
    distribution as GraphTrajectron.sample on the decoded z: same means and spreads."""
    from gp3_ros.prediction.graph.evaluation import sample_given_latents

    cfg = ModelConfig(node_hidden=8, edge_hidden=4, decoder_hidden=16, gmm_components=3,
                      latent_values=4, pz_hidden=8, attention_hidden=4, future_hidden=8)
    torch.manual_seed(3)
    model = GraphTrajectron(cfg).eval()
    with torch.no_grad():
        model.head.weight.mul_(30.0)  # far-apart components with unequal weights
        x = torch.randn(2, model.x_dim)
        v = torch.randn(2, 2)
        g_all = model.decode(x, model.all_latents(2), v)
        z = torch.tensor([[1] * 20000, [3] * 20000])
        gen = torch.Generator().manual_seed(0)
        a = sample_given_latents(g_all, z, cfg.dt, gen)
        ref = model.sample(model.decode(x, model.latent_onehot(z[:, :1]).expand(2, 20000, -1), v),
                           gen)
    assert a.shape == ref.shape == (2, 20000, 7, 2)
    assert torch.allclose(a.mean(1), ref.mean(1), atol=0.05 * float(ref.std(1).max()) + 0.02)
    assert torch.allclose(a.std(1), ref.std(1), rtol=0.05, atol=0.02)
