"""Validation studies of the point estimate of a trained model (no retraining).

``python -m gp3_ros.prediction.graph.studies --eth-ucy ROOT --split eth [--part val] [--json]``

On one split's windows (the validation part by default: never choose on test), the ADE / FDE
of the most likely trajectory for each inference-time choice of the existing model:
``component_estimate`` (mode / mean) x ``latent_estimate`` with ``inference_modes`` (the single
most likely z, or the p(z|x)-weighted average of the top 3, 5, 10, 25 z), and a blend
``a * model + (1 - a) * constant velocity``; constant velocity alone for reference. Used to
check whether a cheaper or better point estimate exists (docs/predictor.md, "ETH/UCY").
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

CHOICES = [("most_likely", 1), ("expected", 3), ("expected", 5), ("expected", 10),
           ("expected", 25)]
BLENDS = [0.0, 0.25, 0.5, 0.75, 0.9, 1.0]


def _errors(xy: np.ndarray, fut: np.ndarray) -> dict[str, float]:
    e = np.linalg.norm(xy - fut, axis=-1)
    return {"ade": float(e.mean()), "fde": float(e[:, -1].mean())}


def point_estimate_study(model, ws, batch_size: int = 1024) -> dict:
    """ADE / FDE per point-estimate choice on the windows ``ws`` (see the module doc)."""
    import torch

    from gp3_ros.prediction.baselines import ConstantVelocityPredictor, KinematicBaselineConfig
    from gp3_ros.prediction.graph.evaluation import baseline_outputs, model_outputs

    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    cfg0 = model.cfg

    def predict() -> np.ndarray:
        with torch.no_grad():
            return np.concatenate([
                model_outputs(model, ws.subset(np.arange(s, min(s + batch_size, len(ws)))), 1,
                              torch.Generator(), with_nll=False, with_samples=False)["xy"]
                for s in range(0, len(ws), batch_size)])

    cv = baseline_outputs(ConstantVelocityPredictor(KinematicBaselineConfig(horizon=ws.horizon)),
                          ws, 1, np.random.default_rng(0))["xy"]
    out = {"n_windows": len(ws), "constant_velocity": _errors(cv, fut), "choices": {},
           "blend_with_constant_velocity": {}}
    try:
        for comp in ("mode", "mean"):
            for lat, modes in CHOICES:
                model.cfg = dataclasses.replace(cfg0, component_estimate=comp,
                                                latent_estimate=lat, inference_modes=modes)
                out["choices"][f"{comp}/{lat}/{modes}"] = _errors(predict(), fut)
    finally:
        model.cfg = cfg0
    shipped = predict()
    out["shipped_choice"] = (f"{cfg0.component_estimate}/{cfg0.latent_estimate}/"
                             f"{cfg0.inference_modes}")
    for a in BLENDS:
        out["blend_with_constant_velocity"][f"{a:.2f}"] = _errors(a * shipped + (1 - a) * cv,
                                                                   fut)
    return out


def main(argv: list[str] | None = None) -> int:
    import torch

    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--eth-ucy", required=True, help="ETH/UCY root (<split>/<part>/*.txt)")
    ap.add_argument("--split", default="eth", choices=ETH_UCY_SPLITS)
    ap.add_argument("--part", default="val", choices=["train", "val", "test"])
    ap.add_argument("--model", help="checkpoint (default: models/predictor/eth_ucy/<split>.pt)")
    ap.add_argument("--json", action="store_true", help="print the JSON report")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    path = args.model or models_dir() / "predictor" / "eth_ucy" / f"{args.split}.pt"
    model, cfg, _, _ = load_checkpoint(path)
    ws = load_eth_ucy(args.eth_ucy, args.split, args.part, cfg.history, cfg.horizon,
                      cfg.edge_radius, cfg.max_neighbours)
    r = point_estimate_study(model, ws)
    if args.json:
        print(json.dumps(r, indent=1))
    else:
        print(f"{args.split}/{args.part}: {r['n_windows']} windows; constant velocity "
              f"{r['constant_velocity']['ade']:.4f} / {r['constant_velocity']['fde']:.4f}")
        for k, v in r["choices"].items():
            print(f"  {k:<24} {v['ade']:.4f} / {v['fde']:.4f}")
        for k, v in r["blend_with_constant_velocity"].items():
            print(f"  blend a={k:<15} {v['ade']:.4f} / {v['fde']:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
