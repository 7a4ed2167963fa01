"""``gp3 train-predictor``: train the vehicle or pedestrian graph model.

Data: a ``gp3 collect`` output (``--data DIR``: trains on ``train/``, selects on ``val/``) or
ETH/UCY (``--eth-ucy ROOT --split eth|hotel|univ|zara1|zara2``: the split's ``train/`` and
``val/``). See docs/predictor.md for the files written and the exact commands of the shipped
weights.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from gp3_ros.cli.common import add_json_flag, emit_json, int_range, log, positive_int, seed_int
from gp3_ros.core.config import to_dict
from gp3_ros.core.errors import InputError

#: accepted --horizon values (the model config's own bounds, ModelConfig.horizon)
HORIZON_RANGE = (1, 50)


def register(sub) -> None:
    p = sub.add_parser("train-predictor", help="train the graph trajectory predictor",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--class", dest="agent_class", required=True,
                   choices=["vehicle", "pedestrian"], help="which model")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", type=Path, help="gp3 collect output directory")
    src.add_argument("--eth-ucy", type=Path, help="ETH/UCY root (leave-one-out splits)")
    p.add_argument("--split", default=None,
                   help="ETH/UCY split (eth, hotel, univ, zara1, zara2); with --data: the "
                        "training part (default train; validation is always val)")
    p.add_argument("--out", type=Path, required=True, help="checkpoint to write (.pt)")
    p.add_argument("--steps", type=positive_int, default=None, help="optimiser steps (default: config)")
    p.add_argument("--horizon", type=int_range(*HORIZON_RANGE), default=None,
                   help="predicted steps of dt (default: config model.horizon, 7; 12 = the "
                        "ETH/UCY protocol); written into the checkpoint's config")
    p.add_argument("--resume", action="store_true", help="continue from OUT.train.pt")
    p.add_argument("--seed", type=seed_int, default=0, help="random seed (default 0)")
    p.add_argument("--config", type=Path, default=None, help="predictor YAML (default shipped)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy imports stay inside run: `gp3 --help` imports every subcommand module
    import torch

    from gp3_ros.prediction import datasets as D
    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.training import train

    torch.set_num_threads(1)
    cfg = load_predictor_config(args.config)
    cc = cfg.for_class(args.agent_class)
    mc, tc = cc.model, cc.train
    if args.horizon is not None:
        mc = dataclasses.replace(mc, horizon=args.horizon)
    if args.steps is not None and args.steps < 1:
        raise InputError(f"--steps = {args.steps} must be >= 1")
    if args.out.suffix != ".pt":
        raise InputError(f"--out = {args.out} must end in .pt")
    common = dict(history=mc.history, horizon=mc.horizon, radius=mc.edge_radius,
                  max_neighbours=mc.max_neighbours)
    if args.eth_ucy is not None:
        if args.split is None:
            raise InputError(f"--split is required with --eth-ucy (one of {D.ETH_UCY_SPLITS})")
        tr = D.load_eth_ucy(args.eth_ucy, args.split, "train", **common)
        va = D.load_eth_ucy(args.eth_ucy, args.split, "val", **common)
        source = {"source": "eth_ucy", "split": args.split}
    else:
        part = args.split or "train"
        tr = D.load_collect(args.data, part, args.agent_class,
                            neighbour_classes=mc.neighbour_classes, **common)
        try:
            va = D.load_collect(args.data, "val", args.agent_class,
                                neighbour_classes=mc.neighbour_classes, **common)
        except InputError:
            va = None
            log("no validation episodes: the last step is kept")
        source = {"source": "gp3_collect", "data": str(args.data), "split": part}
    log(f"{len(tr)} training windows, {0 if va is None else len(va)} validation windows")
    summary = train(args.agent_class, mc, tc, tr, va, args.out, steps=args.steps,
                    seed=args.seed, resume=args.resume,
                    meta={**source, "train_config": to_dict(tc)},
                    show_progress=not args.no_progress, log=log)
    log(f"wrote {args.out} (best val {tc.selection_metric} {summary['best']:.4f} at step "
        f"{summary['best_step']}), {summary['seconds']:.0f} s")
    if args.json:
        emit_json({"out": str(args.out), **{k: v for k, v in summary.items()}})
    return 0
