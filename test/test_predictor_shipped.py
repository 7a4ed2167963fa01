"""The shipped predictor weights load, validate and beat constant velocity on fixed slices.

The slices in test/data/ are held out from the shipped models (see make_predictor_fixtures.py):
the ETH/UCY ``eth`` test scene for the pedestrian model (trained on the other four scenes) and
the held-out town of the SUMO collection for the vehicle model.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gp3_ros.core.paths import models_dir
from gp3_ros.prediction.checkpoint import load_checkpoint
from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, WindowSet
from gp3_ros.prediction.graph.evaluation import evaluate

torch.set_num_threads(1)
DATA = Path(__file__).resolve().parent / "data"
PRED = models_dir() / "predictor"


def _report(model_file: Path, slice_file: Path) -> dict:
    model, cfg, cls, obj = load_checkpoint(model_file)
    ws = WindowSet.load(slice_file)
    assert len(ws) >= 100
    return evaluate(model, ws, samples=20, seed=0)


@pytest.mark.parametrize("name", ["vehicle.pt", "pedestrian.pt"] +
                         [f"eth_ucy/{s}.pt" for s in ETH_UCY_SPLITS])
def test_shipped_files_are_small_and_valid(name):
    p = PRED / name
    assert p.is_file(), f"{p} is not shipped"
    assert p.stat().st_size < 2_000_000
    model, cfg, cls, obj = load_checkpoint(p)
    assert cls == ("vehicle" if name == "vehicle.pt" else "pedestrian")
    assert cfg.history == 8 and cfg.horizon == 7 and cfg.dt == pytest.approx(0.4)
    assert "optimizer" not in obj  # the shipped file is the selected model, not a train state


@pytest.mark.slow
def test_shipped_pedestrian_model_beats_constant_velocity():
    r = _report(PRED / "pedestrian.pt", DATA / "eth_test_slice.npz")
    m, cv = r["model"], r["constant_velocity"]
    assert m["nll"] < cv["nll"]
    assert m["min_ade_20"] < cv["min_ade_20"] and m["min_fde_20"] < cv["min_fde_20"]
    # The most likely trajectory is NOT asserted: on the ETH scene it is about 6 % worse than
    # constant velocity (docs/predictor.md, "Results"); the distribution is what beats it.
    assert m["ade"] < cv["ade"] * 1.25


@pytest.mark.slow
def test_shipped_eth_split_model_blended_is_below_constant_velocity_on_eth():
    """The ETH/UCY split model for ``eth`` (trained on the other four scenes) ships with the
    along / across blend its nested folds chose (docs/predictor.md, "Issue 12, eighth
    session"): on the slice of the eth scene, which it never saw, its most likely prediction
    is below constant velocity in ADE and FDE, where the model alone is above it."""
    r = _report(PRED / "eth_ucy" / "eth.pt", DATA / "eth_test_slice.npz")
    m, cv = r["model"], r["constant_velocity"]
    assert "blended" in r["model_most_likely"]
    assert m["ade"] < cv["ade"] and m["fde"] < cv["fde"]
    model, *_ = load_checkpoint(PRED / "eth_ucy" / "eth.pt")
    model.cv_blend = None
    alone = evaluate(model, WindowSet.load(DATA / "eth_test_slice.npz"), samples=20, seed=0)
    assert alone["model"]["ade"] > cv["ade"]
    assert alone["model"]["min_ade_20"] == pytest.approx(m["min_ade_20"])  # samples: the model's


@pytest.mark.slow
def test_shipped_vehicle_model_beats_constant_velocity():
    f = DATA / "sumo_vehicle_test_slice.npz"
    r = _report(PRED / "vehicle.pt", f)
    m, cv = r["model"], r["constant_velocity"]
    assert m["ade"] < cv["ade"] and m["fde"] < cv["fde"]
    assert m["nll"] < cv["nll"]
    assert m["min_ade_20"] < cv["min_ade_20"]


@pytest.mark.parametrize("model_name,slice_name", [("pedestrian.pt", "eth_test_slice.npz"),
                                                    ("vehicle.pt", "sumo_vehicle_test_slice.npz")])
def test_fast_inference_of_shipped_models_equals_the_reference(model_name, slice_name):
    """The inference path of GraphPredictor (graph/fast.py) computes the same function as the
    evaluated reference path of model.py, on the shipped weights and held-out windows."""
    from gp3_ros.prediction.graph.evaluation import window_tensors
    from gp3_ros.prediction.graph.fast import FastInference

    model, cfg, cls, obj = load_checkpoint(PRED / model_name)
    fi = FastInference(model)
    t = window_tensors(WindowSet.load(DATA / slice_name))
    args = (t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"], t["nb_class"])
    with torch.inference_mode():
        i1, i2 = model.prepare(*args), fi.prepare(*args)
        for k in ("node", "edges", "edge_any", "v_now"):
            assert torch.allclose(getattr(i1, k), getattr(i2, k), atol=1e-6), k
        x = model.encode(i1)
        assert torch.allclose(x, fi.encode(i1), atol=1e-5)
        lp = torch.log_softmax(model.p_z(x), -1)
        ref = model.top_modes(x, lp, i1.v_now, cfg.inference_modes)
        fast = fi.top_modes(x, lp, i1.v_now, cfg.inference_modes)
        for u, v in zip(ref, fast):
            assert torch.allclose(u, v, rtol=1e-5, atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("n_veh,n_ped", [(50, 30), (7, 23)])
def test_joint_fast_predictor_equals_the_reference_on_shipped_weights(n_veh, n_ped):
    """GraphPredictor's joint path (both shipped models decoded as one stacked pass, rows padded
    when the models have different row counts) equals the reference path on the bench scene."""
    import numpy as np

    from gp3_ros.benchmarks.predictor import make_scene
    from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner

    veh = ModelRunner.from_file(PRED / "vehicle.pt")
    ped = ModelRunner.from_file(PRED / "pedestrian.pt")
    scene = make_scene(n_veh, n_ped, seed=3)
    fast = GraphPredictor(veh, ped, config=_precision("fp32"))
    ref = GraphPredictor(veh, ped, reference=True)
    a = fast.predict(scene)
    fast.predict(make_scene(n_ped, n_veh, seed=4))  # other shapes in between (reused buffers)
    a2, b = fast.predict(scene), ref.predict(scene)
    for k in ("xy", "sigma", "mode_xy", "mode_sigma", "mode_prob"):
        assert np.allclose(getattr(a, k), getattr(b, k), rtol=1e-5, atol=1e-5), k
        assert np.array_equal(getattr(a, k), getattr(a2, k)), k
    assert not np.allclose(a.xy, fast.fallback.predict(scene).xy, atol=1e-2)  # the models ran
    # bf16 recurrent product (what `auto` picks on AMX / AVX-512 bf16 CPUs): within a few mm on
    # these scenes (measured max 7 mm), deterministic across calls
    bf = GraphPredictor(veh, ped, config=_precision("bf16"))
    c = bf.predict(scene)
    bf.predict(make_scene(n_ped, n_veh, seed=4))
    assert np.array_equal(c.xy, bf.predict(scene).xy)
    assert np.abs(c.xy - b.xy).max() < 0.03 and np.abs(c.mode_xy - b.mode_xy).max() < 0.05
    assert np.abs(c.sigma - b.sigma).max() < 0.03
    assert np.allclose(c.mode_prob, b.mode_prob, rtol=1e-5, atol=1e-5)


def _precision(precision: str):
    from dataclasses import replace

    from gp3_ros.prediction.graph import load_predictor_config

    cfg = load_predictor_config()
    return replace(cfg, inference=replace(cfg.inference, decoder_precision=precision))
