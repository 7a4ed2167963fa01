"""``gp3 fit-blend``: on a small ETH/UCY-shaped root, each split's model is written with the blend
its nested folds score best, and evaluating that checkpoint (the path of ``gp3 eval-predictor``)
gives exactly the report's test figure for that blend; bad input is a one-line error."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from gp3_ros.cli.main import main as gp3
from gp3_ros.prediction.checkpoint import load_checkpoint, save_checkpoint
from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy
from gp3_ros.prediction.graph.blend_fit import BLEND_KINDS, ETH_UCY_SCENE_FILES, ade_fde
from gp3_ros.prediction.graph.evaluation import model_outputs
from test_predictor_model import _perturbed, small_config

CFG = small_config(neighbour_classes=["pedestrian"], edge_radius=3.0, inference_modes=3)


def eth_ucy_like(root, seed: int = 8) -> None:
    """Every split's train / val / test files, a few pedestrians walking straight in each."""
    rng = np.random.default_rng(seed)
    stems = {st: sc for sc, sts in ETH_UCY_SCENE_FILES.items() for st in sts}

    def walkers() -> str:
        rows = []
        for a in range(4):
            p0, v = rng.uniform(-3, 3, 2), rng.normal(0, 1, 2)
            for t in range(18):
                x, y = p0 + v * t * 0.4 + rng.normal(0, 0.05, 2)
                rows.append(f"{10 * t}\t{a}.0\t{x:.3f}\t{y:.3f}")
        return "\n".join(sorted(rows, key=lambda r: int(r.split()[0]))) + "\n"

    for split in ETH_UCY_SPLITS:
        for part in ("train", "val", "test"):
            d = root / split / part
            d.mkdir(parents=True)
            for st, sc in stems.items():
                if (sc == split) == (part == "test"):
                    (d / f"{st}_{part}.txt").write_text(walkers())


def split_and_nested_models(models, nested) -> None:
    """A model per split and a sub-model per (split, held-out training scene)."""
    models.mkdir()
    nested.mkdir()
    for i, split in enumerate(ETH_UCY_SPLITS):
        save_checkpoint(models / f"{split}.pt", "pedestrian", CFG, _perturbed(CFG, 20 + i))
        for sc in ETH_UCY_SCENE_FILES:
            if sc != split:
                save_checkpoint(nested / f"{split}-{sc}.pt", "pedestrian", CFG,
                                _perturbed(CFG, 40 + i))


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fit_blend")
    eth_ucy_like(tmp / "eth_ucy")
    split_and_nested_models(tmp / "models", tmp / "nested")
    args = ["fit-blend", "--eth-ucy", str(tmp / "eth_ucy"), "--nested-models", str(tmp / "nested"),
            "--models-dir", str(tmp / "models"), "--nested-roots", str(tmp / "roots"),
            "--out", str(tmp / "blended"), "--report", str(tmp / "report.json"), "--steps", "60"]
    assert gp3(args) == 0
    return tmp


@pytest.mark.slow
def test_fit_blend_writes_models_that_evaluate_as_reported(fitted):
    report = json.loads((fitted / "report.json").read_text())
    for split in ETH_UCY_SPLITS:
        r = report["splits"][split]
        kind = r["written_blend"]["kind"]
        assert kind in BLEND_KINDS and set(BLEND_KINDS) <= set(r["test"])
        assert r[kind]["fit_score"] == min(r[k]["fit_score"] for k in BLEND_KINDS)
        assert len(r["folds"]) == 4 and split not in {f["held_out_scene"] for f in r["folds"]}
        m, _, _, obj = load_checkpoint(fitted / "blended" / f"{split}.pt")
        assert m.cv_blend is not None and obj["meta"]["cv_blend"]["kind"] == kind
        assert obj["meta"]["cv_blend"]["command"].startswith("gp3 fit-blend --eth-ucy ")
        src = load_checkpoint(fitted / "models" / f"{split}.pt")[3]
        assert all(torch.equal(obj["state_dict"][k], v) for k, v in src["state_dict"].items())
        ws = load_eth_ucy(fitted / "eth_ucy", split, "test", CFG.history, CFG.horizon,
                          CFG.edge_radius, CFG.max_neighbours)
        with torch.inference_mode():
            xy = model_outputs(m, ws, 1, torch.Generator().manual_seed(0), with_nll=False,
                               with_samples=False)["xy"]
        got = ade_fde(xy, ws.node_xy[:, ws.history:].astype(np.float64))
        assert got["ade"] == pytest.approx(r["test"][kind]["ade"], rel=1e-5)
        assert got["fde"] == pytest.approx(r["test"][kind]["fde"], rel=1e-5)
        assert got != r["test"]["model"]  # the blend changed the prediction
    want = np.mean([report["splits"][s]["test"][report["splits"][s]["written_blend"]["kind"]]
                    ["ade"] for s in ETH_UCY_SPLITS])
    assert report["test_mean"]["written"]["ade"] == pytest.approx(want)


def test_fit_blend_bad_input_is_one_line(tmp_path, capsys):
    (tmp_path / "eth_ucy").mkdir()
    assert gp3(["fit-blend", "--eth-ucy", str(tmp_path / "nope"), "--nested-models",
                str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"gp3 fit-blend: error: --eth-ucy = {str(tmp_path / 'nope')!r} is not a "
                   "directory"]
    (tmp_path / "models").mkdir()
    assert gp3(["fit-blend", "--eth-ucy", str(tmp_path / "eth_ucy"), "--nested-models",
                str(tmp_path), "--models-dir", str(tmp_path / "models"), "--out",
                str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "eth.pt is missing" in err[0]
    assert not (tmp_path / "out").exists()


def test_fit_blend_refuses_sub_models_of_another_horizon(tmp_path, capsys):
    """A 12-step split model blended from 7-step folds would get the wrong intercepts (or, with
    one intercept, silently a blend fitted for another horizon): a one-line error, nothing
    written."""
    eth_ucy_like(tmp_path / "eth_ucy")
    split_and_nested_models(tmp_path / "models", tmp_path / "nested")
    cfg12 = small_config(neighbour_classes=["pedestrian"], edge_radius=3.0, inference_modes=3,
                         horizon=12)
    save_checkpoint(tmp_path / "models" / "hotel.pt", "pedestrian", cfg12, _perturbed(cfg12, 5))
    assert gp3(["fit-blend", "--eth-ucy", str(tmp_path / "eth_ucy"), "--nested-models",
                str(tmp_path / "nested"), "--models-dir", str(tmp_path / "models"),
                "--nested-roots", str(tmp_path / "roots"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "hotel-eth.pt predicts 7 steps" in err[0] and err[0].endswith(" 12")
    assert not (tmp_path / "out").exists()
