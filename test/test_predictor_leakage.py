"""No future leakage: what the predictor sees of a window depends on its observed positions only.

Trajectron++'s public ETH/UCY preprocessing took velocities and accelerations with central
differences over the whole track, so the inputs at "now" held the next two positions (its
best-of-20 went from 0.21 / 0.41 to about 0.32 / 0.55 m once fixed, docs/predictor.md). Here every
future position of ETH/UCY-format windows (8 observed -> 12 predicted; a synthetic crowd, as CI
has no dataset: test/eth_ucy_scene.py) is replaced and the window
extraction (neighbour choice, neighbour histories), the model's inputs (node state p, v, a,
heading frame, edge sums, last velocity), its outputs (most likely trajectory, its blend with
constant velocity where the checkpoint has one, sigma, samples) and the baselines' must not move;
only the scores against the (new) ground truth may.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
import torch

from gp3_ros.core.state import PEDESTRIAN
from gp3_ros.prediction import datasets as D
from gp3_ros.prediction.baselines import (ConstantAccelerationPredictor,
                                          ConstantVelocityPredictor, KinematicBaselineConfig)
from gp3_ros.prediction.checkpoint import load_checkpoint
from gp3_ros.prediction.graph.evaluation import baseline_outputs, model_outputs, window_tensors
from gp3_ros.prediction.graph.model import backward_states
from eth_ucy_scene import write_crowd_scene

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
HISTORY, HORIZON = 8, 12
N_WINDOWS = 96


def _scene_windows(grid: D.SceneGrid, horizon: int = HORIZON) -> D.WindowSet:
    return D.extract_windows(grid, HISTORY, horizon, 3.0, 16, PEDESTRIAN, [PEDESTRIAN])


def _with_new_future(ws: D.WindowSet, seed: int = 1) -> D.WindowSet:
    """The same windows with every future position replaced (far off, random)."""
    rng = np.random.default_rng(seed)
    out = ws.subset(np.arange(len(ws)))
    h = ws.history
    out.node_xy = out.node_xy.copy()
    fut = out.node_xy[:, h:]
    out.node_xy[:, h:] = (fut + rng.normal(0.0, 3.0, fut.shape) + 7.0).astype(np.float32)
    return out


@pytest.fixture(scope="module")
def scene(tmp_path_factory) -> Path:
    return write_crowd_scene(tmp_path_factory.mktemp("eth_ucy") / "crowd.txt")


@pytest.fixture(scope="module")
def windows(scene) -> D.WindowSet:
    ws = _scene_windows(D.read_eth_ucy_file(scene))
    idx = np.linspace(0, len(ws) - 1, N_WINDOWS).astype(np.int64)
    return ws.subset(idx)


def test_window_extraction_uses_observed_positions_only(scene):
    """Moving every agent after frame ``t`` leaves the windows at ``t`` as they were except their
    targets' futures: neighbours are chosen, ordered and recorded from the history."""
    grid = D.read_eth_ucy_file(scene)
    ws = _scene_windows(grid)
    counts = np.bincount(ws.frame - grid.frame0)
    t = int(np.argmax(counts))  # the frame (grid index) with the most targets
    assert counts[t] >= 3
    moved = D.SceneGrid(grid.xy.copy(), grid.present, grid.agent_class, grid.agent_ids,
                        grid.frame0)
    rng = np.random.default_rng(0)
    moved.xy[t + 1:] += rng.normal(0.0, 2.0, moved.xy[t + 1:].shape)
    ws2 = _scene_windows(moved)
    a = ws.subset(np.flatnonzero(ws.frame - grid.frame0 == t))
    b = ws2.subset(np.flatnonzero(ws2.frame - grid.frame0 == t))
    assert np.array_equal(a.agent, b.agent)
    assert np.array_equal(a.node_xy[:, :HISTORY], b.node_xy[:, :HISTORY])
    assert not np.allclose(a.node_xy[:, HISTORY:], b.node_xy[:, HISTORY:])
    for name in ("nb_xy", "nb_valid", "nb_class"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.nb_valid.any()  # the scene has neighbours at t, so the check bites


def test_node_states_at_the_observed_steps_ignore_the_future(windows):
    """p, v, a of the observed steps, computed on the whole window (history and future), equal
    those of the history alone and do not move with the future (a central difference reaches
    one step ahead and fails here)."""
    h = HISTORY
    full = torch.from_numpy(windows.node_xy.astype(np.float32))
    other = torch.from_numpy(_with_new_future(windows).node_xy.astype(np.float32))
    ones = torch.ones(full.shape[:2], dtype=torch.bool)
    st_full = backward_states(full, ones, 0.4)[:, :h]
    st_other = backward_states(other, ones, 0.4)[:, :h]
    st_hist = backward_states(full[:, :h], ones[:, :h], 0.4)
    assert torch.equal(st_full, st_other)
    assert torch.equal(st_full, st_hist)
    # and they are backward differences: v_now = (p_now - p_prev) / dt
    v_now = (full[:, h - 1] - full[:, h - 2]) / 0.4
    assert torch.allclose(st_hist[:, -1, 2:4], v_now, atol=1e-5)


def _shipped(rel: str) -> Path:
    return REPO / "models" / "predictor" / rel


@pytest.mark.parametrize("checkpoint", ["eth_ucy_12/eth.pt", "eth_ucy/eth.pt"])
def test_model_inputs_and_outputs_ignore_the_future(windows, scene, checkpoint):
    """The shipped 8 -> 12 model and the 8 -> 7 one, each with its ``cv_blend`` (fitted on
    training scenes only; it reads the history too)."""
    model, mc, _, obj = load_checkpoint(_shipped(checkpoint))
    ws = windows
    if mc.horizon != ws.horizon:
        ws = _scene_windows(D.read_eth_ucy_file(scene), mc.horizon)
        ws = ws.subset(np.linspace(0, len(ws) - 1, N_WINDOWS).astype(np.int64))
    assert obj.get("cv_blend") is not None  # the blend path is covered
    other = _with_new_future(ws)

    ta, tb = window_tensors(ws), window_tensors(other)
    for k in ta:
        if k != "fut_xy":
            assert torch.equal(ta[k], tb[k]), k
    assert not torch.allclose(ta["fut_xy"], tb["fut_xy"])
    args = ("node_xy", "node_valid", "nb_xy", "nb_valid", "nb_class")
    ia = model.prepare(*(ta[k] for k in args))
    ib = model.prepare(*(tb[k] for k in args))
    for f in fields(ia):
        assert torch.equal(getattr(ia, f.name), getattr(ib, f.name)), f.name

    def run(w):
        return model_outputs(model, w, 20, torch.Generator().manual_seed(0), kde_samples=50,
                             kde_generator=torch.Generator().manual_seed(1))

    oa, ob = run(ws), run(other)
    for k in ("xy", "sigma", "samples"):
        assert np.array_equal(oa[k], ob[k]), k
    assert not np.allclose(oa["nll"], ob["nll"])  # the scores do see the (new) ground truth
    assert not np.allclose(oa["kde_nll"], ob["kde_nll"])

    bc = KinematicBaselineConfig(horizon=mc.horizon)
    for cls in (ConstantVelocityPredictor, ConstantAccelerationPredictor):
        pa = baseline_outputs(cls(bc), ws, 20, np.random.default_rng(0))
        pb = baseline_outputs(cls(bc), other, 20, np.random.default_rng(0))
        for k in ("xy", "sigma", "samples"):
            assert np.array_equal(pa[k], pb[k]), (cls.name, k)
