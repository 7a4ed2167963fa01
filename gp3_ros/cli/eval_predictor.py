"""``gp3 eval-predictor``: the graph model beside constant velocity / acceleration.

``--model vehicle|pedestrian|PATH --data DIR``: a ``gp3 collect`` output, its ``test/`` part.
``--benchmark eth-ucy --data ROOT``: the five ETH/UCY leave-one-out splits, each with its shipped
checkpoint (``models/predictor/eth_ucy/<split>.pt``, or ``--models-dir``) on its test scene
(``--split val``: on its validation part, the other four scenes' val files); the top-level
keys are the mean of the five, ``splits`` holds each one.
Horizon: every checkpoint records the steps it predicts and is scored on windows of that length,
the constant-velocity / -acceleration baselines on the same. ``--horizon N`` asks for N steps:
a checkpoint of another horizon is an error; with ``--benchmark`` and no ``--models-dir`` it picks
``models/predictor/eth_ucy_<N>/`` for N other than the config's (``--horizon 12``: the field's
8 -> 12 protocol, docs/predictor.md).
Metrics are defined in gp3_ros/prediction/graph/evaluation.py and docs/predictor.md.
"""

from __future__ import annotations

from pathlib import Path

from gp3_ros.cli.common import (add_json_flag, emit_json, int_range, log, positive_int,
                                progress)
from gp3_ros.cli.train_predictor import HORIZON_RANGE
from gp3_ros.core.errors import InputError
from gp3_ros.core.paths import models_dir, share_dir


def register(sub) -> None:
    p = sub.add_parser("eval-predictor", help="evaluate the trajectory predictor vs baselines",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default=None,
                   help="vehicle, pedestrian (the shipped weights) or a checkpoint path")
    p.add_argument("--data", type=Path, required=True,
                   help="gp3 collect output (its test/ part), or the ETH/UCY root with "
                        "--benchmark eth-ucy")
    p.add_argument("--benchmark", choices=["eth-ucy"], default=None,
                   help="the ETH/UCY five-split benchmark")
    p.add_argument("--split", default="test", choices=["train", "val", "test"],
                   help="part of the gp3 collect output, or of each ETH/UCY split with "
                        "--benchmark (default test)")
    p.add_argument("--models-dir", type=Path, default=None,
                   help="directory of <split>.pt for --benchmark (default the shipped ones)")
    p.add_argument("--config", type=Path, default=None, help="predictor YAML (default shipped)")
    p.add_argument("--horizon", type=int_range(*HORIZON_RANGE), default=None,
                   help="predicted steps of dt the checkpoints must have (default: each "
                        "checkpoint's own); with --benchmark and no --models-dir, N other than "
                        "the config's picks models/predictor/eth_ucy_<N>/")
    p.add_argument("--samples", type=positive_int, default=None, help="best-of-N samples (default 20)")
    p.add_argument("--kde-samples", type=int_range(0, 100000), default=None,
                   help="samples per window of the KDE NLL (default config eval.kde_samples, "
                        "2000; 0 = skip it)")
    add_json_flag(p)
    p.set_defaults(func=run)


def resolve_model_path(spec: str, cfg) -> tuple[Path, str | None]:
    """'vehicle' / 'pedestrian' -> the shipped file; anything else is a path."""
    if spec in ("vehicle", "pedestrian"):
        rel = getattr(cfg.inference, f"{spec}_weights")
        p = Path(rel)
        return (p if p.is_absolute() else share_dir() / p), spec
    return Path(spec), None


def benchmark_models_dir(models_root: Path, horizon: int | None, config_horizon: int) -> Path:
    """The shipped ETH/UCY split models of a horizon: ``eth_ucy/`` (the config's, the planner's
    8 -> 7) or ``eth_ucy_<N>/`` (e.g. ``eth_ucy_12/``, the field's 8 -> 12)."""
    if horizon is None or horizon == config_horizon:
        return models_root / "predictor" / "eth_ucy"
    return models_root / "predictor" / f"eth_ucy_{horizon}"


def run(args) -> int:
    # heavy imports stay inside run: `gp3 --help` imports every subcommand module
    import torch

    from gp3_ros.prediction import datasets as D
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.evaluation import evaluate, mean_reports, table

    torch.set_num_threads(1)
    cfg = load_predictor_config(args.config)
    samples = args.samples if args.samples is not None else cfg.eval.samples
    if samples < 1:
        raise InputError(f"--samples = {samples} must be >= 1")
    kde = args.kde_samples if args.kde_samples is not None else cfg.eval.kde_samples
    if kde == 1 or kde < 0:
        raise InputError(f"--kde-samples = {kde} must be 0 (off) or >= 2")

    def eval_on(model, mc, ws, title):
        rep = evaluate(model, ws, samples=samples, seed=cfg.eval.seed,
                       batch_size=cfg.eval.batch_size, baseline_config=cfg.baseline,
                       progress=lambda it: progress(it, desc=title), kde_samples=kde)
        for line in table(rep, f"{title}: {rep['n_windows']} windows"):
            log(line)
        return rep

    def checked(path):
        model, mc, cls, obj = load_checkpoint(path)
        if args.horizon is not None and mc.horizon != args.horizon:
            raise InputError(f"--horizon = {args.horizon}: checkpoint {path} predicts "
                             f"{mc.horizon} steps (model horizon recorded in it)")
        return model, mc, cls, obj

    if args.benchmark == "eth-ucy":
        mdir = args.models_dir or benchmark_models_dir(models_dir(), args.horizon,
                                                      cfg.pedestrian.model.horizon)
        loaded = {split: checked(mdir / f"{split}.pt") for split in D.ETH_UCY_SPLITS}
        horizons = sorted({m[1].horizon for m in loaded.values()})
        if len(horizons) > 1:  # checked before any work
            raise InputError(f"--models-dir {mdir}: the split models predict different "
                             f"horizons {horizons}; the mean needs one")
        reports = {}
        for split, (model, mc, _, _) in loaded.items():
            ws = D.load_eth_ucy(args.data, split, args.split, mc.history, mc.horizon,
                                mc.edge_radius, mc.max_neighbours)
            reports[split] = eval_on(model, mc, ws, split)
        mean = mean_reports(list(reports.values()))
        for line in table(mean, "mean of the five splits"):
            log(line)
        out = {**mean, "splits": reports}
        out["n_windows"] = int(sum(r["n_windows"] for r in reports.values()))
    else:
        if args.model is None:
            raise InputError("--model is required (vehicle, pedestrian or a checkpoint path)")
        path, _ = resolve_model_path(args.model, cfg)
        model, mc, cls, obj = checked(path)
        ws = D.load_collect(args.data, args.split, cls, mc.history, mc.horizon, mc.edge_radius,
                            mc.max_neighbours, mc.neighbour_classes)
        if len(ws) == 0:
            raise InputError(f"--data {args.data}: no {cls} windows in {args.split}/")
        out = eval_on(model, mc, ws, f"{cls} {args.split}")
        out["checkpoint"] = str(path)
    out["horizon"] = int(mc.horizon)
    if args.json:
        emit_json(out)
    return 0
