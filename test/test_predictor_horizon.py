"""``--horizon N`` of ``gp3 train-predictor`` / ``gp3 eval-predictor``: validated on the command
line, recorded in the checkpoint (so evaluating a 12-step model needs no flag and asking for
another horizon is a clear error), the baselines predicting the same horizon; and the shipped
8 -> 12 ETH/UCY models (``models/predictor/eth_ucy_12/``)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from gp3_ros.cli.eval_predictor import benchmark_models_dir
from gp3_ros.cli.main import main as gp3
from gp3_ros.core.state import PEDESTRIAN
from gp3_ros.prediction import datasets as D
from gp3_ros.prediction.checkpoint import load_checkpoint, read_checkpoint
from gp3_ros.prediction.graph.evaluation import model_outputs
from eth_ucy_scene import write_crowd_scene

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
SHIPPED_12 = REPO / "models" / "predictor" / "eth_ucy_12"


@pytest.mark.parametrize("command", [
    ["train-predictor", "--class", "pedestrian", "--eth-ucy", "x", "--split", "eth",
     "--out", "x.pt"],
    ["eval-predictor", "--benchmark", "eth-ucy", "--data", "x"]])
@pytest.mark.parametrize("value", ["0", "51", "twelve"])
def test_bad_horizon_is_a_one_line_error(command, value, capsys):
    with pytest.raises(SystemExit) as e:
        gp3(command + ["--horizon", value])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--horizon" in err and value in err


def walkers_root(root: Path, seed: int = 3, frames: int = 26) -> None:
    """Every split's train / val / test files: a few pedestrians walking (and turning a little)
    long enough for 8 -> 12 windows."""
    rng = np.random.default_rng(seed)
    for split in D.ETH_UCY_SPLITS:
        for part in ("train", "val", "test"):
            d = root / split / part
            d.mkdir(parents=True)
            rows = []
            for a in range(5):
                p, v = rng.uniform(-4, 4, 2), rng.normal(0, 1, 2)
                turn = rng.normal(0, 0.05)
                c, s = np.cos(turn), np.sin(turn)
                for t in range(frames):
                    rows.append((10 * t, a, p[0], p[1]))
                    v = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])
                    p = p + v * 0.4 + rng.normal(0, 0.02, 2)
            rows.sort()
            (d / f"scene_{part}.txt").write_text(
                "".join(f"{f}\t{a}.0\t{x:.3f}\t{y:.3f}\n" for f, a, x, y in rows))


@pytest.fixture(scope="module")
def trained_12(tmp_path_factory):
    """A 3-step pedestrian model at horizon 12, as every split's model of a models dir."""
    tmp = tmp_path_factory.mktemp("horizon")
    root = tmp / "eth_ucy"
    walkers_root(root)
    out = tmp / "run" / "eth.pt"
    assert gp3(["train-predictor", "--class", "pedestrian", "--eth-ucy", str(root), "--split",
                "eth", "--horizon", "12", "--out", str(out), "--steps", "3",
                "--no-progress"]) == 0
    models = tmp / "models"
    models.mkdir()
    for split in D.ETH_UCY_SPLITS:
        shutil.copy(out, models / f"{split}.pt")
    return root, out, models


def test_the_checkpoint_records_its_horizon(trained_12):
    _, out, _ = trained_12
    obj = read_checkpoint(out)
    assert obj["config"]["horizon"] == 12 and obj["config"]["history"] == 8
    _, mc, _, _ = load_checkpoint(out)
    assert mc.horizon == 12


def test_eval_of_a_12_step_model_needs_no_flag_and_scores_12_steps(trained_12, capsys):
    root, _, models = trained_12
    capsys.readouterr()
    assert gp3(["eval-predictor", "--benchmark", "eth-ucy", "--data", str(root), "--models-dir",
                str(models), "--kde-samples", "0", "--samples", "5", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["horizon"] == 12
    split = rep["splits"]["eth"]
    for name in ("model", "constant_velocity", "constant_acceleration"):
        assert len(split[name]["per_step"]["ade"]) == 12, name
    assert split["model"]["per_step"]["t"][-1] == pytest.approx(4.8)
    # the baseline is constant velocity over the 12 steps (backward difference, observed only)
    ws = D.load_eth_ucy(root, "eth", "test", 8, 12, 3.0, 16)
    xy = ws.node_xy.astype(np.float64)
    v = xy[:, 7] - xy[:, 6]
    cv = xy[:, 7][:, None] + v[:, None] * np.arange(1, 13)[None, :, None]
    err = np.linalg.norm(cv - xy[:, 8:], axis=-1)
    assert split["constant_velocity"]["ade"] == pytest.approx(err.mean(), rel=1e-9)
    assert split["constant_velocity"]["fde"] == pytest.approx(err[:, -1].mean(), rel=1e-9)
    # the same with the flag
    assert gp3(["eval-predictor", "--benchmark", "eth-ucy", "--data", str(root), "--models-dir",
                str(models), "--horizon", "12", "--kde-samples", "0", "--samples", "5",
                "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["constant_velocity"] == rep["constant_velocity"]


def test_a_horizon_mismatch_is_a_clear_error(trained_12, tmp_path, capsys):
    root, out, models = trained_12
    capsys.readouterr()
    rc = gp3(["eval-predictor", "--benchmark", "eth-ucy", "--data", str(root), "--models-dir",
              str(models), "--horizon", "7", "--kde-samples", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert "--horizon = 7" in err[0] and "predicts 12 steps" in err[0]
    # a models dir whose splits predict different horizons has no mean
    mixed = tmp_path / "mixed"
    shutil.copytree(models, mixed)
    shutil.copy(REPO / "models" / "predictor" / "eth_ucy" / "hotel.pt", mixed / "hotel.pt")
    rc = gp3(["eval-predictor", "--benchmark", "eth-ucy", "--data", str(root), "--models-dir",
              str(mixed), "--kde-samples", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "different horizons [7, 12]" in err[0]


def test_default_benchmark_models_dir_follows_the_horizon():
    root = REPO / "models"
    assert benchmark_models_dir(root, None, 7) == root / "predictor" / "eth_ucy"
    assert benchmark_models_dir(root, 7, 7) == root / "predictor" / "eth_ucy"
    assert benchmark_models_dir(root, 12, 7) == SHIPPED_12


@pytest.mark.parametrize("split", D.ETH_UCY_SPLITS)
def test_shipped_12_step_models_load_and_predict_12_steps(split, tmp_path):
    path = SHIPPED_12 / f"{split}.pt"
    model, mc, cls, obj = load_checkpoint(path)
    assert cls == "pedestrian" and (mc.history, mc.horizon, mc.dt) == (8, 12, 0.4)
    assert obj["meta"]["split"] == split and obj["meta"]["source"] == "eth_ucy"
    assert "optimizer" not in obj and "train_state" not in obj
    scene = write_crowd_scene(tmp_path / "crowd.txt")  # CI has no dataset: a synthetic crowd
    ws = D.extract_windows(D.read_eth_ucy_file(scene), mc.history, mc.horizon, mc.edge_radius,
                           mc.max_neighbours, PEDESTRIAN, [PEDESTRIAN])
    assert len(ws) >= 64
    ws = ws.subset(np.arange(min(64, len(ws))))
    out = model_outputs(model, ws, 4, torch.Generator().manual_seed(0), with_nll=False)
    assert out["xy"].shape == (len(ws), 12, 2) and out["samples"].shape == (len(ws), 4, 12, 2)
    assert np.isfinite(out["xy"]).all()
    # the blend with constant velocity, fitted for 12 steps, moves only the most likely trajectory
    blend = model.cv_blend
    assert blend is not None and obj["meta"]["cv_blend"]["command"].startswith("gp3 fit-blend ")
    assert len(blend.b) in (1, 12) and (blend.b_across is None or len(blend.b_across) == len(blend.b))
    model.cv_blend = None
    bare = model_outputs(model, ws, 4, torch.Generator().manual_seed(0), with_nll=False)
    assert np.array_equal(out["samples"], bare["samples"])
    assert np.array_equal(out["sigma"], bare["sigma"])
    assert not np.allclose(out["xy"], bare["xy"])
