"""Research code in studies/ (not installed): its predictor studies still score what they say,
on top of the product's blend inputs."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from gp3_ros.core.state import PEDESTRIAN
from gp3_ros.prediction.datasets import extract_windows, grid_from_rows
from gp3_ros.prediction.graph.blend_fit import ade_fde, blend_inputs
from gp3_ros.prediction.graph.evaluation import model_outputs
from test_predictor_model import _perturbed, small_config

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # studies/ is run from the repository root, never installed

from studies.predictor import (gate_grid, gate_weight, gated_blend_errors,  # noqa: E402
                               point_estimate_study)


def test_point_estimate_study_ends_of_the_blend_are_cv_and_the_shipped_choice():
    rng = np.random.default_rng(2)
    f, ids, xy = [], [], []
    for a in range(6):
        t = np.arange(0, 24)
        f.append(t)
        ids.append(np.full(t.size, a))
        xy.append(rng.uniform(-3, 3, 2) + rng.normal(0, 1, 2) * t[:, None] * 0.4)
    g = grid_from_rows(np.concatenate(f), np.concatenate(ids), np.concatenate(xy),
                       np.full(6 * 24, PEDESTRIAN, np.uint8))
    ws = extract_windows(g, 8, 7, 3.0, 8, PEDESTRIAN, [PEDESTRIAN])
    m = _perturbed(small_config(neighbour_classes=["pedestrian"], inference_modes=3), 3)
    r = point_estimate_study(m, ws)
    blend = r["blend_with_constant_velocity"]
    assert blend["0.00"] == pytest.approx(r["constant_velocity"])
    assert blend["1.00"] == pytest.approx(r["choices"][r["shipped_choice"]])
    assert r["shipped_choice"] == "mode/expected/3" and m.cfg.inference_modes == 3
    assert len(r["choices"]) == 10 and r["choices"]["mode/most_likely/1"] != r["choices"][
        "mode/expected/25"]


@pytest.mark.slow
def test_gated_blend_study_ends_are_the_shipped_estimate_and_cv():
    rng = np.random.default_rng(3)
    f, ids, xy = [], [], []
    for a in range(6):
        t = np.arange(0, 24)
        f.append(t)
        ids.append(np.full(t.size, a))
        xy.append(rng.uniform(-3, 3, 2) + rng.normal(0, 1, 2) * t[:, None] * 0.4)
    g = grid_from_rows(np.concatenate(f), np.concatenate(ids), np.concatenate(xy),
                       np.full(6 * 24, PEDESTRIAN, np.uint8))
    ws = extract_windows(g, 8, 7, 3.0, 8, PEDESTRIAN, [PEDESTRIAN])
    m = _perturbed(small_config(neighbour_classes=["pedestrian"], inference_modes=3), 3)
    d = blend_inputs(m, ws)
    ref = model_outputs(m, ws, 1, torch.Generator(), with_nll=False, with_samples=False)
    np.testing.assert_array_equal(d["xy"], ref["xy"])  # the shipped estimate
    np.testing.assert_array_equal(d["sigma_T"], ref["sigma"][:, -1])
    d7 = blend_inputs(m, ws, batch_size=7)  # batches: the same up to float rounding
    np.testing.assert_allclose(d7["xy"], d["xy"], atol=1e-5)
    assert (d["spread_T"] <= d["sigma_T"] + 1e-9).all() and (d["mode_sigma_T"] > 0).all()
    on = gated_blend_errors(d, {"measure": "sigma_T", "gate": "ramp", "s0": 1e6, "s1": 2e6})
    off = gated_blend_errors(d, {"measure": "sigma_T", "gate": "ramp", "s0": -2.0, "s1": -1.0})
    assert on["mean_w"] == 1.0 and off["mean_w"] == 0.0
    assert on["ade"] == ade_fde(d["xy"], d["fut"])["ade"]
    assert off["fde"] == pytest.approx(ade_fde(d["cv"], d["fut"])["fde"])
    u = np.linspace(0, 3, 31)
    v = np.linspace(0, 2, 31)
    grid = gate_grid()
    assert len(grid) > len(gate_grid(speed=False)) and any("v0" in g for g in grid)
    for s in grid:  # every gate is in [0, 1], non-increasing in the uncertainty, non-decreasing
        w = gate_weight(u, s, np.full_like(u, 1.0))  # in the speed
        assert ((w >= 0) & (w <= 1)).all() and (np.diff(w) <= 0).all()
        w = gate_weight(np.full_like(v, 0.2), s, v)
        assert ((w >= 0) & (w <= 1)).all() and (np.diff(w) >= 0).all()
    # the speed: over the last history step; a speed factor beyond every agent's speed is CV
    np.testing.assert_allclose(d["speed"], np.linalg.norm(
        ws.node_xy[:, 7] - ws.node_xy[:, 6], axis=-1) / 0.4, rtol=1e-6)
    slow = gated_blend_errors(d, {"measure": "sigma_T", "gate": "ramp", "s0": 1e6, "s1": 2e6,
                                  "v0": 1e6, "v1": 1e6})
    assert slow["mean_w"] == 0.0 and slow["ade"] == pytest.approx(off["ade"])
    with pytest.raises(ValueError, match="speed"):
        gate_weight(u, {"measure": "sigma_T", "gate": "exp", "s": 1.0, "v0": 0.1, "v1": 0.2})
