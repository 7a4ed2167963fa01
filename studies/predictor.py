"""Research: validation studies of the point estimate of a trained model (no retraining).

Not part of the installed package: run from the repository root (``python -m studies.predictor
...``). What a shipped model depends on, the blend fit of ``cv_blend``, is product code
(:mod:`gp3_ros.prediction.graph.blend_fit`, ``gp3 fit-blend``); these studies import it.

``python -m studies.predictor --eth-ucy ROOT --split eth [--part val] [--json]``

On one split's windows (the validation part by default: never choose on test), the ADE / FDE
of the most likely trajectory for each inference-time choice of the existing model:
``component_estimate`` (mode / mean) x ``latent_estimate`` with ``inference_modes`` (the single
most likely z, or the p(z|x)-weighted average of the top 3, 5, 10, 25 z), and a blend
``a * model + (1 - a) * constant velocity``; constant velocity alone for reference. Used to
check whether a cheaper or better point estimate exists (docs/predictor.md, "ETH/UCY").

``python -m studies.predictor --precision --eth-ucy ROOT`` (the five splits'
test windows with their shipped models) or ``--precision --data DIR [--model vehicle]`` (a
``gp3 collect`` output's test part): the most likely trajectory of ``GraphPredictor``'s fast
path in float32 and with the bf16 decoder recurrence, beside the reference path of model.py
(what ``gp3 eval-predictor`` measures): ADE / FDE of each, and the bf16 - fp32 difference per
window with its standard error (docs/predictor.md "Speed").

``python -m studies.predictor --combinations --eth-ucy ROOT [--part val]
[--models-dir DIR]``: other combinations of a model's modes (polar mean, direction / length
swaps with constant velocity, blends) on the five splits.

``python -m studies.predictor --scenes --eth-ucy ROOT`` (or ``--scenes --data
DIR``): the same on whole test scenes through ``GraphPredictor.predict`` (every agent present
at a frame predicted in one call, the run-time path with the native scene-graph inputs), fast
fp32 / bf16 beside the reference path.

``python -m studies.predictor --gated-blend --eth-ucy ROOT [--json]
[--out FILE]``: a blend with constant velocity gated by the model's own uncertainty, per agent
``w * model + (1 - w) * CV`` with ``w = g(u)``, ``u`` the model's predicted spread at the final
step (its total sigma, or only the spread between its modes, or the top mode's own sigma) and
``g`` a ramp (1 below ``s0``, 0 above ``s1``) or ``exp(-u / s)``, times an optional speed factor
``h(v)`` (0 below ``v0``, 1 above ``v1``, ``v`` the observed speed at the last history step:
a standing pedestrian's heading is noise, and constant velocity then predicts standing still);
the grid is scored on the five splits' validation parts only, one setting chosen there (the
smallest mean of ADE / ADE_CV + FDE / FDE_CV), and only that setting (beside constant velocity,
the shipped estimate, the fixed blend chosen the same way and the best setting without the
speed factor) is then evaluated on test, once.

``python -m studies.predictor --nested-gate --eth-ucy ROOT --nested-models DIR
[--nested-roots DIR] [--out FILE]``: the same grid chosen per split on nested leave-one-scene-out
folds of the split's own training scenes (:func:`nested_scene_roots`: a sub-model trained
without one of them, scored on it), which, unlike the validation parts (the training scenes'
own), measure what the test measures, a scene the model never saw; then the split's shipped
model on its test scene with its chosen setting, once. Several ``--nested-models`` directories
(and as many ``--models-dir``) make each model an ensemble of seeds, their point estimates
averaged (``blend_fit.ensemble_inputs``). Beside the grid, the three blends of ``gp3
fit-blend`` are fitted on the same folds (``blend_fit.fit_split_blends``: one weight per agent,
one with an intercept per horizon step, and one that also weighs the part of the model's
departure across the last velocity apart) and scored on test; ``gp3 fit-blend`` writes each
split's model with the blend its folds score best.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np
import torch  # a research script: it runs models, so torch is needed from the start

from gp3_ros.core.files import write_json_atomic
from gp3_ros.core.paths import models_dir
from gp3_ros.prediction.baselines import ConstantVelocityPredictor, KinematicBaselineConfig
from gp3_ros.prediction.checkpoint import load_checkpoint
from gp3_ros.prediction.datasets import (CLASS_IDS, ETH_UCY_SPLITS, episode_dirs, eth_ucy_files,
                                         load_collect, load_eth_ucy, read_episode,
                                         read_eth_ucy_file)
from gp3_ros.prediction.graph import load_predictor_config
from gp3_ros.prediction.graph.blend_fit import (BLEND_KINDS, ade_fde, blend_inputs,
                                                fit_split_blends, fold_score,
                                                learned_blend_errors, nested_fold_inputs,
                                                nested_scene_roots, split_test_inputs,
                                                top_mode_batches)
from gp3_ros.prediction.graph.evaluation import baseline_outputs, model_outputs, window_tensors
from gp3_ros.prediction.graph.fast import FastInference, decode_joint
from gp3_ros.prediction.graph.predictor import GraphPredictor, ModelRunner
from gp3_ros.prediction.interface import AgentHistories


CHOICES = [("most_likely", 1), ("expected", 3), ("expected", 5), ("expected", 10),
           ("expected", 25)]
BLENDS = [0.0, 0.25, 0.5, 0.75, 0.9, 1.0]


def point_estimate_study(model, ws, batch_size: int = 1024) -> dict:
    """ADE / FDE per point-estimate choice on the windows ``ws`` (see the module doc)."""
    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    cfg0 = model.cfg

    def predict() -> np.ndarray:  # under the model's current cfg (changed in the loop)
        return _reference_xy(model, ws, batch_size)

    cv = baseline_outputs(ConstantVelocityPredictor(KinematicBaselineConfig(horizon=ws.horizon)),
                          ws, 1, np.random.default_rng(0))["xy"]
    out = {"n_windows": len(ws), "constant_velocity": ade_fde(cv, fut), "choices": {},
           "blend_with_constant_velocity": {}}
    try:
        for comp in ("mode", "mean"):
            for lat, modes in CHOICES:
                model.cfg = dataclasses.replace(cfg0, component_estimate=comp,
                                                latent_estimate=lat, inference_modes=modes)
                out["choices"][f"{comp}/{lat}/{modes}"] = ade_fde(predict(), fut)
    finally:
        model.cfg = cfg0
    shipped = predict()
    out["shipped_choice"] = (f"{cfg0.component_estimate}/{cfg0.latent_estimate}/"
                             f"{cfg0.inference_modes}")
    for a in BLENDS:
        out["blend_with_constant_velocity"][f"{a:.2f}"] = ade_fde(a * shipped + (1 - a) * cv,
                                                                   fut)
    return out


def _reference_xy(model, ws, batch_size: int) -> np.ndarray:
    """Most likely trajectories (N, T, 2) of the reference evaluation path, in batches."""
    with torch.no_grad():
        return np.concatenate([
            model_outputs(model, ws.subset(np.arange(s, min(s + batch_size, len(ws)))), 1,
                          torch.Generator(), with_nll=False, with_samples=False)["xy"]
            for s in range(0, len(ws), batch_size)])


def along_track_study(model, ws, batch_size: int = 1024) -> dict:
    """Point estimates that combine the model with constant velocity's direction: the model's
    displacement split into its part along the last velocity (the speed profile, where the
    model is better than constant velocity: people slow down) and the part across it (where
    it is worse on held-out scenes), ``along + b * across``, for agents faster than
    ``v_min``; slower agents get ``a * model + (1 - a) * CV``. ADE / FDE per (b, v_min, a)."""
    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    ml = _reference_xy(model, ws, batch_size)
    cv = baseline_outputs(ConstantVelocityPredictor(KinematicBaselineConfig(horizon=ws.horizon)),
                          ws, 1, np.random.default_rng(0))["xy"]
    h = ws.history
    now = ws.node_xy[:, h - 1].astype(np.float64)
    v = (ws.node_xy[:, h - 1] - ws.node_xy[:, h - 2]).astype(np.float64) / model.cfg.dt
    speed = np.linalg.norm(v, axis=-1)
    u = v / np.maximum(speed, 1e-9)[:, None]
    d = ml - now[:, None]
    along = (d * u[:, None]).sum(-1, keepdims=True) * u[:, None]
    across = d - along
    out = {"n_windows": len(ws), "constant_velocity": ade_fde(cv, fut),
           "model": ade_fde(ml, fut), "variants": {}}
    for b in (0.0, 0.25, 0.5, 0.75, 1.0):
        for v_min in (0.0, 0.3, 0.6):
            for a in (0.0, 0.5, 1.0):
                fast = now[:, None] + along + b * across
                slow = a * ml + (1 - a) * cv
                xy = np.where((speed >= max(v_min, 1e-6))[:, None, None], fast, slow)
                out["variants"][f"b={b:.2f} v_min={v_min:.1f} a={a:.1f}"] = ade_fde(xy, fut)
    return out


def combination_study(model, ws, batch_size: int = 1024) -> dict:
    """Other combinations of the top ``inference_modes`` modes (local frame, per step): the
    shipped ``expected`` mean; ``polar``: its direction with the probability-weighted mean of
    the modes' distances from the current position (averaging divergent modes shortens the
    mean path; this keeps the length); the model's direction with constant velocity's length
    and the reverse; blends ``a * expected + (1 - a) * CV``. ADE / FDE of each."""
    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    outs: dict[str, list] = {}
    cfg = model.cfg
    steps = torch.arange(1, cfg.horizon + 1)[None, :, None] * cfg.dt
    with torch.inference_mode():
        for inp, mu, _, lp in top_mode_batches(model, ws, batch_size):
            w = torch.softmax(lp, -1)[..., None, None]
            mean = (w * mu).sum(1)
            r = (w[..., 0] * mu.norm(dim=-1)).sum(1)[..., None]
            cv = inp.v_now[:, None] * steps

            def unit(a):
                return a / a.norm(dim=-1, keepdim=True).clamp(min=1e-9)

            cands = {"expected": mean, "polar": unit(mean) * r,
                     "model direction, CV length": unit(mean) * cv.norm(dim=-1, keepdim=True),
                     "CV direction, model length": unit(cv) * r, "constant velocity": cv}
            for a in (0.25, 0.5, 0.75):
                cands[f"blend a={a}"] = a * mean + (1 - a) * cv
                cands[f"polar blend a={a}"] = a * unit(mean) * r + (1 - a) * cv
            for k, v in cands.items():
                outs.setdefault(k, []).append(model.to_world(inp, v).double().numpy())
    return {"n_windows": len(ws),
            "variants": {k: ade_fde(np.concatenate(v), fut) for k, v in outs.items()}}


def _combinations_main(args) -> int:
    mdir = Path(args.models_dir) if args.models_dir else models_dir() / "predictor" / "eth_ucy"
    report = {}
    for split in ETH_UCY_SPLITS:
        model, cfg, _, _ = load_checkpoint(mdir / f"{split}.pt")
        ws = load_eth_ucy(args.eth_ucy, split, args.part, cfg.history, cfg.horizon,
                          cfg.edge_radius, cfg.max_neighbours)
        report[split] = combination_study(model.eval(), ws)
    keys = list(report[ETH_UCY_SPLITS[0]]["variants"])
    report["mean"] = {k: {m: float(np.mean([report[s]["variants"][k][m]
                                            for s in ETH_UCY_SPLITS])) for m in ("ade", "fde")}
                      for k in keys}
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for k, v in report["mean"].items():
            print(f"{args.part} mean  {k:<28} {v['ade']:.4f} / {v['fde']:.4f}")
    return 0


GATE_MEASURES = ("sigma_T", "spread_T", "mode_sigma_T")
GATE_RAMP_S0 = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.75, 1.0)
GATE_RAMP_WIDTH = (0.05, 0.1, 0.25, 0.5, 1.0, 2.0)
GATE_EXP_S = (0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
FIXED_BLENDS = (0.25, 0.5, 0.75, 0.9)
#: speed factor ramps (m/s): (v0, v1); (0, 0) is "no speed factor"
GATE_SPEED = ((0.0, 0.0),) + tuple((v0, round(v0 + wd, 4))
                                   for v0 in (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0)
                                   for wd in (0.0, 0.1, 0.2, 0.4, 0.8))


def gate_grid(speed: bool = True) -> list[dict]:
    """The settings of the gated blend: per uncertainty measure, the ramps and exponentials,
    each with every speed factor (``speed``) or with none."""
    out = []
    for m in GATE_MEASURES:
        for s0 in GATE_RAMP_S0:
            for wd in GATE_RAMP_WIDTH:
                out.append({"measure": m, "gate": "ramp", "s0": s0, "s1": round(s0 + wd, 4)})
        for sc in GATE_EXP_S:
            out.append({"measure": m, "gate": "exp", "s": sc})
    if not speed:
        return out
    return [{**g, "v0": v0, "v1": v1} if v0 > 0 else g for g in out for v0, v1 in GATE_SPEED]


def gate_name(g: dict) -> str:
    if g["gate"] == "ramp":
        name = f"{g['measure']} ramp s0={g['s0']:.2f} s1={g['s1']:.2f}"
    else:
        name = f"{g['measure']} exp s={g['s']:.2f}"
    if "v0" in g:
        name += f" speed v0={g['v0']:.2f} v1={g['v1']:.2f}"
    return name


def speed_factor(v: np.ndarray, v0: float, v1: float) -> np.ndarray:
    """0 below ``v0`` m/s, 1 above ``v1``, linear between (a step at ``v0`` when equal)."""
    if v1 > v0:
        return np.clip((v - v0) / (v1 - v0), 0.0, 1.0)
    return (v >= v0).astype(np.float64)


def gate_weight(u: np.ndarray, g: dict, speed: np.ndarray | None = None) -> np.ndarray:
    """Weight on the model in [0, 1], non-increasing in the uncertainty ``u`` (m) and, with a
    speed factor (``v0`` in ``g``), non-decreasing in the observed ``speed`` (m/s)."""
    if g["gate"] == "ramp":
        w = np.clip((g["s1"] - u) / (g["s1"] - g["s0"]), 0.0, 1.0)
    else:
        w = np.exp(-u / g["s"])
    if "v0" in g:
        if speed is None:
            raise ValueError(f"gate {gate_name(g)!r} needs the observed speed")
        w = w * speed_factor(speed, g["v0"], g["v1"])
    return w


def gated_blend_errors(d: dict, g: dict) -> dict[str, float]:
    """ADE / FDE of the gated blend ``g`` on the inputs ``d`` of :func:`blend_inputs`,
    and the mean weight on the model."""
    w = gate_weight(d[g["measure"]], g, d.get("speed"))
    r = ade_fde(w[:, None, None] * d["xy"] + (1 - w[:, None, None]) * d["cv"], d["fut"])
    r["mean_w"] = float(w.mean())
    return r


def _mean_over(report: dict, splits, key: str) -> dict[str, float]:
    return {m: float(np.mean([report[s][key][m] for s in splits]))
            for m in report[splits[0]][key]}


def _gated_main(args) -> int:
    """Grid on validation, choice there, test for the chosen setting only (module doc)."""
    mdir = Path(args.models_dir) if args.models_dir else models_dir() / "predictor" / "eth_ucy"
    grid = gate_grid()
    models, val = {}, {}
    for split in ETH_UCY_SPLITS:
        model, cfg, _, _ = load_checkpoint(mdir / f"{split}.pt")
        models[split] = (model.eval(), cfg)
        ws = load_eth_ucy(args.eth_ucy, split, "val", cfg.history, cfg.horizon,
                          cfg.edge_radius, cfg.max_neighbours)
        d = blend_inputs(model.eval(), ws)
        r = {"n_windows": len(ws), "constant_velocity": ade_fde(d["cv"], d["fut"]),
             "shipped": ade_fde(d["xy"], d["fut"]),
             "uncertainty_median": {m: float(np.median(d[m])) for m in GATE_MEASURES},
             "fixed": {}, "gated": {}}
        for a in FIXED_BLENDS:
            r["fixed"][f"a={a:.2f}"] = ade_fde(a * d["xy"] + (1 - a) * d["cv"], d["fut"])
        for g in grid:
            r["gated"][gate_name(g)] = gated_blend_errors(d, g)
        val[split] = r
        print(f"val {split}: {len(ws)} windows", flush=True)

    def score(split_rows: dict) -> float:  # mean over splits of ADE/ADE_CV + FDE/FDE_CV
        return float(np.mean([split_rows[s]["ade"] / val[s]["constant_velocity"]["ade"]
                              + split_rows[s]["fde"] / val[s]["constant_velocity"]["fde"]
                              for s in ETH_UCY_SPLITS]))

    rows = []
    for g in grid:
        k = gate_name(g)
        per = {s: val[s]["gated"][k] for s in ETH_UCY_SPLITS}
        rows.append({"name": k, "setting": g, "score": score(per),
                     **{m: float(np.mean([per[s][m] for s in ETH_UCY_SPLITS]))
                        for m in ("ade", "fde", "mean_w")}})
    rows.sort(key=lambda r: r["score"])
    fixed_rows = []
    for a in FIXED_BLENDS:
        k = f"a={a:.2f}"
        per = {s: val[s]["fixed"][k] for s in ETH_UCY_SPLITS}
        fixed_rows.append({"name": k, "a": a, "score": score(per),
                           **{m: float(np.mean([per[s][m] for s in ETH_UCY_SPLITS]))
                              for m in ("ade", "fde")}})
    fixed_rows.sort(key=lambda r: r["score"])
    chosen, chosen_fixed = rows[0]["setting"], fixed_rows[0]["a"]
    no_speed = next(r for r in rows if "v0" not in r["setting"])  # the third session's grid
    ref = {"constant_velocity": score({s: val[s]["constant_velocity"] for s in ETH_UCY_SPLITS}),
           "shipped": score({s: val[s]["shipped"] for s in ETH_UCY_SPLITS})}
    report = {
        "selection": "the smallest mean over the five splits' val parts of ADE / ADE_CV + "
                     "FDE / FDE_CV; test evaluated only for the chosen settings",
        "grid_size": len(grid), "chosen": chosen, "chosen_name": rows[0]["name"],
        "chosen_fixed_blend": chosen_fixed, "chosen_without_speed": no_speed["setting"],
        "chosen_without_speed_name": no_speed["name"],
        "val": {"mean": {"constant_velocity": {**_mean_over(val, ETH_UCY_SPLITS,
                                                            "constant_velocity"),
                                               "score": ref["constant_velocity"]},
                         "shipped": {**_mean_over(val, ETH_UCY_SPLITS, "shipped"),
                                     "score": ref["shipped"]}},
                "ranked": rows[:50], "fixed_ranked": fixed_rows,
                "per_split": {s: {k: v for k, v in r.items() if k != "gated"}
                              for s, r in val.items()}},
        "test": {}}
    for split in ETH_UCY_SPLITS:
        model, cfg = models[split]
        ws = load_eth_ucy(args.eth_ucy, split, "test", cfg.history, cfg.horizon,
                          cfg.edge_radius, cfg.max_neighbours)
        d = blend_inputs(model, ws)
        report["test"][split] = {
            "n_windows": len(ws), "constant_velocity": ade_fde(d["cv"], d["fut"]),
            "shipped": ade_fde(d["xy"], d["fut"]), "gated": gated_blend_errors(d, chosen),
            "gated_without_speed": gated_blend_errors(d, no_speed["setting"]),
            "fixed": ade_fde(chosen_fixed * d["xy"] + (1 - chosen_fixed) * d["cv"], d["fut"]),
            "uncertainty_median": {m: float(np.median(d[m])) for m in GATE_MEASURES}}
        print(f"test {split}: {len(ws)} windows", flush=True)
    report["test"]["mean"] = {k: _mean_over(report["test"], ETH_UCY_SPLITS, k)
                              for k in ("constant_velocity", "shipped", "gated",
                                        "gated_without_speed", "fixed")}
    tm = report["test"]["mean"]
    report["target_met"] = bool(tm["gated"]["ade"] < tm["constant_velocity"]["ade"]
                                and tm["gated"]["fde"] < tm["constant_velocity"]["fde"])
    if args.out:
        write_json_atomic(args.out, report, sort_keys=False)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        vm = report["val"]["mean"]
        for k in ("constant_velocity", "shipped"):
            print(f"val mean  {k:<44} {vm[k]['ade']:.4f} / {vm[k]['fde']:.4f}  "
                  f"score {vm[k]['score']:.4f}")
        for r in fixed_rows[:1] + rows[:10]:
            print(f"val mean  {r['name']:<44} {r['ade']:.4f} / {r['fde']:.4f}  "
                  f"score {r['score']:.4f}")
        for s in list(ETH_UCY_SPLITS) + ["mean"]:
            t = report["test"][s]
            print(f"test {s:<6} " + "  ".join(f"{k} {t[k]['ade']:.4f} / {t[k]['fde']:.4f}"
                                              for k in ("constant_velocity", "shipped",
                                                        "gated", "gated_without_speed",
                                                        "fixed")))
        print(f"target met (gated below CV on the test mean, ADE and FDE): "
              f"{report['target_met']}")
    return 0


def _nested_main(args) -> int:
    """The gated blend chosen per split on nested leave-one-scene-out folds of its own training
    scenes (:func:`nested_scene_roots`; sub-models ``--nested-models DIR/<split>-<scene>.pt``),
    then the split's shipped model on its test scene with that setting, once."""
    nested = [Path(d) for d in args.nested_models]  # one directory per ensemble member
    roots = Path(args.nested_roots) if args.nested_roots else nested[0] / "roots"
    folds = nested_scene_roots(args.eth_ucy, roots)
    mdirs = ([Path(d) for d in args.models_dir] if args.models_dir
             else [models_dir() / "predictor" / "eth_ucy"])
    if len(mdirs) != len(nested):
        raise ValueError(f"--models-dir has {len(mdirs)} ensemble members and --nested-models "
                         f"{len(nested)}: give both the same number of directories")
    grid = gate_grid()
    report = {"ensemble_members": len(nested),
              "selection": "per split: the smallest mean, over the four nested folds of its "
                           "training scenes (each scene held out of a sub-model's training in "
                           "turn, scored on that scene's train + val files), of ADE / ADE_CV + "
                           "FDE / FDE_CV; the split's test scene is not used while choosing",
              "grid_size": len(grid), "fixed_blends": list(FIXED_BLENDS), "splits": {}}
    for split in ETH_UCY_SPLITS:
        fold_inputs, fold_info = nested_fold_inputs(args.eth_ucy, split, folds, nested,
                                                    lambda m: print(m, flush=True))
        cv_rows = [f["constant_velocity"] for f in fold_info]
        shipped_rows = [f["model"] for f in fold_info]
        fold_rows = {gate_name(g): [gated_blend_errors(d, g) for d in fold_inputs]
                     for g in grid}
        fixed_rows = {a: [ade_fde(a * d["xy"] + (1 - a) * d["cv"], d["fut"])
                          for d in fold_inputs] for a in FIXED_BLENDS}
        ranked = sorted(({"setting": g, "name": gate_name(g),
                          "score": fold_score(fold_rows[gate_name(g)], cv_rows)}
                         for g in grid), key=lambda r: r["score"])
        fixed = sorted(({"a": a, "score": fold_score(fixed_rows[a], cv_rows)}
                        for a in FIXED_BLENDS), key=lambda r: r["score"])
        chosen = ranked[0]["setting"]
        blends = fit_split_blends(fold_inputs)  # what gp3 fit-blend fits and writes
        del fold_inputs
        d, n_windows = split_test_inputs(args.eth_ucy, split, mdirs)
        a = fixed[0]["a"]
        report["splits"][split] = {
            "folds": fold_info, "nested_score": {
                "constant_velocity": 2.0, "model": fold_score(shipped_rows, cv_rows),
                "chosen": ranked[0]["score"], "fixed": fixed[0]["score"],
                **{f"{k}_fit": blends[k]["fit_score"] for k in BLEND_KINDS}},
            **blends,
            "chosen": chosen, "chosen_name": ranked[0]["name"], "ranked": ranked[:10],
            "chosen_fixed_blend": a,
            "test": {"n_windows": n_windows, "constant_velocity": ade_fde(d["cv"], d["fut"]),
                     "shipped": ade_fde(d["xy"], d["fut"]),
                     "gated": gated_blend_errors(d, chosen),
                     **{k: learned_blend_errors(d, blends[k]) for k in BLEND_KINDS},
                     "fixed": ade_fde(a * d["xy"] + (1 - a) * d["cv"], d["fut"])}}
        print(f"{split}: chosen {ranked[0]['name']} (nested score {ranked[0]['score']:.4f}, "
              f"model alone {report['splits'][split]['nested_score']['model']:.4f})",
              flush=True)
    keys = ("constant_velocity", "shipped", "gated") + BLEND_KINDS + ("fixed",)
    mean = {k: {m: float(np.mean([report["splits"][s]["test"][k][m] for s in ETH_UCY_SPLITS]))
                for m in ("ade", "fde")} for k in keys}
    report["test_mean"] = mean
    report["target_met"] = {k: bool(mean[k]["ade"] < mean["constant_velocity"]["ade"]
                                    and mean[k]["fde"] < mean["constant_velocity"]["fde"])
                            for k in ("gated",) + BLEND_KINDS}
    if args.out:
        write_json_atomic(args.out, report, sort_keys=False)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for s in list(ETH_UCY_SPLITS):
            t = report["splits"][s]["test"]
            print(f"test {s:<6} " + "  ".join(f"{k} {t[k]['ade']:.4f} / {t[k]['fde']:.4f}"
                                              for k in keys))
        print("test mean   " + "  ".join(f"{k} {mean[k]['ade']:.4f} / {mean[k]['fde']:.4f}"
                                         for k in keys))
        print(f"below CV on the test mean, ADE and FDE: {report['target_met']}")
    return 0


def fast_path_xy(model, ws, precision: str, batch_size: int = 1024) -> np.ndarray:
    """World-frame most likely trajectories (N, T, 2) of GraphPredictor's fast path
    (:mod:`.fast`, joint decoder at ``precision``) on windows ``ws``."""
    fi = FastInference(model)
    out = []
    with torch.inference_mode():
        for s in range(0, len(ws), batch_size):
            t = window_tensors(ws.subset(np.arange(s, min(s + batch_size, len(ws)))))
            inp = fi.prepare(t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"],
                             t["nb_class"])
            x = fi.encode(inp)
            log_pz = torch.log_softmax(model.p_z(x), -1)
            top, a = fi.decoder_start(x, log_pz, model.cfg.inference_modes)
            b, k = x.shape[0], top.indices.shape[1]
            mu, sig = decode_joint([(fi, a, top.indices, inp.v_now, b, k)], precision)[0]
            out.append(fi.finish(inp, mu, sig, top.values)[0].astype(np.float64))
    return np.concatenate(out)


def precision_study(model, ws, batch_size: int = 1024) -> dict:
    """ADE / FDE of the reference path, the fp32 fast path and the bf16 fast path on ``ws``,
    and the per-window bf16 - fp32 differences (mean and standard error)."""


    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    ref = _reference_xy(model, ws, batch_size)
    res = {"n_windows": len(ws), "reference": ade_fde(ref, fut)}
    per = {}
    for prec in ("fp32", "bf16"):
        xy = fast_path_xy(model, ws, prec, batch_size)
        res[prec] = ade_fde(xy, fut)
        dev = np.abs(xy - ref).max(-1).max(-1)  # per window, metres
        res[prec]["max_abs_vs_reference_m"] = float(dev.max())
        res[prec]["share_over_0.1m"] = float((dev > 0.1).mean())
        res[prec]["share_over_0.01m"] = float((dev > 0.01).mean())
        e = np.linalg.norm(xy - fut, axis=-1)
        per[prec] = (e.mean(-1), e[:, -1])
    n = len(ws)
    for i, key in enumerate(("ade", "fde")):
        d = per["bf16"][i] - per["fp32"][i]
        res[f"{key}_bf16_minus_fp32"] = float(d.mean())
        res[f"{key}_bf16_minus_fp32_se"] = float(d.std(ddof=1) / np.sqrt(max(n, 2)))
        res[f"{key}_se"] = float(per["fp32"][i].std(ddof=1) / np.sqrt(max(n, 2)))
    return res


def scene_study(runner, agent_class: str, grids: list, horizon: int, frame_stride: int = 1,
                dt: float = 0.4) -> dict:
    """``GraphPredictor`` on whole scenes, as at run time: at every ``frame_stride``-th frame of
    each grid, every agent present (its last ``history`` steps, partial histories included) is
    predicted in one call (the shared-candidates path: native scene-graph inputs, stacked
    encoders and decoder), by the fast path in float32, with the bf16 recurrence, and by the
    reference path of model.py. ADE / FDE over the agents of ``agent_class`` with a full
    history and future, the per-agent bf16 - fp32 and fp32 - reference differences (mean and
    standard error), and the largest deviation from the reference over all agents."""
    cfg = load_predictor_config()
    h = runner.cfg.history
    kw = {"vehicle": None, "pedestrian": None, agent_class: runner}
    preds = {}
    for name, prec in (("fp32", "fp32"), ("bf16", "bf16"), ("reference", None)):
        gp = GraphPredictor(kw["vehicle"], kw["pedestrian"], cfg, reference=prec is None)
        gp.precision = prec or "fp32"
        preds[name] = gp
    errs = {k: [] for k in preds}
    dev = {"fp32": 0.0, "bf16": 0.0}
    n_scenes = n_agents = 0

    cls_id = CLASS_IDS[agent_class]
    with torch.inference_mode():
        for g in grids:
            n_f = g.present.shape[0]
            for t in range(h - 1, n_f, frame_stride):
                here = np.flatnonzero(g.present[t])
                if here.size == 0:
                    continue
                xy = g.xy[t - h + 1: t + 1, here].transpose(1, 0, 2).copy()
                valid = g.present[t - h + 1: t + 1, here].T.copy()
                xy[~valid] = 0.0
                hist = AgentHistories(g.agent_ids[here].astype(np.int64),
                                      g.agent_class[here].copy(), xy, valid, dt)
                out = {k: p.predict(hist).xy for k, p in preds.items()}
                n_scenes += 1
                n_agents += here.size
                for k in dev:
                    dev[k] = max(dev[k], float(np.abs(out[k] - out["reference"]).max()))
                if t + horizon >= n_f:
                    continue
                tgt = ((g.present[t - h + 1: t + horizon + 1, here].all(0))
                       & (g.agent_class[here] == cls_id))
                if not tgt.any():
                    continue
                fut = g.xy[t + 1: t + horizon + 1, here[tgt]].transpose(1, 0, 2)
                for k in preds:
                    errs[k].append(np.linalg.norm(out[k][tgt] - fut, axis=-1))
    res = {"n_scenes": n_scenes, "n_agents": n_agents}
    e = {k: np.concatenate(v) for k, v in errs.items()}
    n = e["reference"].shape[0]
    res["n_targets"] = int(n)
    for k, v in e.items():
        res[k] = {"ade": float(v.mean()), "fde": float(v[:, -1].mean())}
    for k in dev:
        res[k]["max_abs_vs_reference_m"] = dev[k]

    def diff(a, b):
        out = {}
        for key, f in (("ade", lambda x: x.mean(-1)), ("fde", lambda x: x[:, -1])):
            d = f(e[a]) - f(e[b])
            out[key] = float(d.mean())
            out[f"{key}_se"] = float(d.std(ddof=1) / np.sqrt(max(n, 2)))
        return out

    res["bf16_minus_fp32"] = diff("bf16", "fp32")
    res["fp32_minus_reference"] = diff("fp32", "reference")
    res["ade_se"] = float(e["reference"].mean(-1).std(ddof=1) / np.sqrt(max(n, 2)))
    res["fde_se"] = float(e["reference"][:, -1].std(ddof=1) / np.sqrt(max(n, 2)))
    return res


def _scenes_main(args) -> int:
    report = {}
    if args.data:
        runner = ModelRunner.from_file(args.model or models_dir() / "predictor" / "vehicle.pt")
        grids = [read_episode(ep) for ep in episode_dirs(args.data, "test")]
        report[str(args.data)] = scene_study(runner, runner.agent_class, grids,
                                             runner.cfg.horizon, args.frame_stride)
    else:
        for split in ETH_UCY_SPLITS:
            runner = ModelRunner.from_file(models_dir() / "predictor" / "eth_ucy"
                                           / f"{split}.pt")
            grids = [read_eth_ucy_file(f) for f in eth_ucy_files(args.eth_ucy, split, "test")]
            report[split] = scene_study(runner, "pedestrian", grids, runner.cfg.horizon,
                                        args.frame_stride)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for k, r in report.items():
            d, q = r["bf16_minus_fp32"], r["fp32_minus_reference"]
            print(f"{k}: {r['n_scenes']} scenes, {r['n_targets']} targets; ADE / FDE reference "
                  f"{r['reference']['ade']:.4f} / {r['reference']['fde']:.4f}, fp32 "
                  f"{r['fp32']['ade']:.4f} / {r['fp32']['fde']:.4f}, bf16 "
                  f"{r['bf16']['ade']:.4f} / {r['bf16']['fde']:.4f}; fp32 - reference "
                  f"{q['ade']:+.6f} +- {q['ade_se']:.6f}; bf16 - fp32 {d['ade']:+.5f} +- "
                  f"{d['ade_se']:.5f} / {d['fde']:+.5f} +- {d['fde_se']:.5f} (SE of ADE / FDE "
                  f"{r['ade_se']:.4f} / {r['fde_se']:.4f}); max |fp32 - ref| "
                  f"{r['fp32']['max_abs_vs_reference_m']:.2e} m, max |bf16 - ref| "
                  f"{r['bf16']['max_abs_vs_reference_m']:.3f} m")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--eth-ucy", help="ETH/UCY root (<split>/<part>/*.txt)")
    ap.add_argument("--precision", action="store_true",
                    help="the fp32 / bf16 fast-path study on test windows (module doc)")
    ap.add_argument("--data", help="with --precision / --scenes: a gp3 collect output (its "
                    "test part)")
    ap.add_argument("--scenes", action="store_true",
                    help="the run-time path on whole test scenes: fast fp32 / bf16 vs the "
                         "reference (module doc)")
    ap.add_argument("--frame-stride", type=int, default=1,
                    help="with --scenes: every this many frames (default 1)")
    ap.add_argument("--along-track", action="store_true",
                    help="the along-track / across-track point-estimate study (all five "
                         "splits, --part, default val)")
    ap.add_argument("--combinations", action="store_true",
                    help="other combinations of the modes (all five splits, --part, default "
                         "val; --models-dir)")
    ap.add_argument("--gated-blend", action="store_true",
                    help="the blend with constant velocity gated by the model's uncertainty: "
                         "grid and choice on val, the chosen setting on test (module doc)")
    ap.add_argument("--nested-gate", action="store_true",
                    help="the gated blend chosen per split on nested leave-one-scene-out folds "
                         "of its own training scenes (needs --nested-models), then test once")
    ap.add_argument("--nested-models", nargs="+", help="with --nested-gate: directory of the "
                    "folds' sub-models <split>-<scene>.pt (several: an ensemble, one directory "
                    "per member, the members' point estimates averaged)")
    ap.add_argument("--nested-roots", help="with --nested-gate: where the folds' symlinked "
                    "ETH/UCY roots are made (default NESTED_MODELS/roots)")
    ap.add_argument("--out", help="with --gated-blend / --nested-gate: also write the JSON "
                    "report here")
    ap.add_argument("--models-dir", nargs="+", help="directory of <split>.pt (default "
                    "models/predictor/eth_ucy); with --nested-gate one per ensemble member, as "
                    "--nested-models; the other studies take one")
    ap.add_argument("--split", default="eth", choices=ETH_UCY_SPLITS)
    ap.add_argument("--part", default="val", choices=["train", "val", "test"])
    ap.add_argument("--model", help="checkpoint (default: models/predictor/eth_ucy/<split>.pt)")
    ap.add_argument("--json", action="store_true", help="print the JSON report")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    if args.frame_stride < 1:
        ap.error(f"--frame-stride = {args.frame_stride} must be >= 1")
    if args.models_dir and not args.nested_gate:  # only --nested-gate takes an ensemble
        if len(args.models_dir) > 1:
            ap.error(f"--models-dir: {len(args.models_dir)} directories given; only "
                     "--nested-gate takes an ensemble")
        args.models_dir = args.models_dir[0]
    if args.precision:
        return _precision_main(args)
    if args.scenes:
        if not (args.eth_ucy or args.data):
            ap.error("--scenes needs --eth-ucy ROOT or --data DIR")
        return _scenes_main(args)
    if args.along_track:
        return _along_main(args)
    if args.nested_gate:
        if not (args.eth_ucy and args.nested_models):
            ap.error("--nested-gate needs --eth-ucy ROOT and --nested-models DIR")
        return _nested_main(args)
    if args.gated_blend:
        if not args.eth_ucy:
            ap.error("--gated-blend needs --eth-ucy ROOT")
        return _gated_main(args)
    if args.combinations:
        if not args.eth_ucy:
            ap.error("--combinations needs --eth-ucy ROOT")
        return _combinations_main(args)
    if not args.eth_ucy:
        ap.error("--eth-ucy is required")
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


def _along_main(args) -> int:
    report = {}
    for split in ETH_UCY_SPLITS:
        model, cfg, _, _ = load_checkpoint(models_dir() / "predictor" / "eth_ucy" / f"{split}.pt")
        ws = load_eth_ucy(args.eth_ucy, split, args.part, cfg.history, cfg.horizon,
                          cfg.edge_radius, cfg.max_neighbours)
        report[split] = along_track_study(model, ws)
    keys = list(report[ETH_UCY_SPLITS[0]]["variants"])
    mean = {k: {m: float(np.mean([report[s]["variants"][k][m] for s in ETH_UCY_SPLITS]))
                for m in ("ade", "fde")} for k in keys}
    for name in ("constant_velocity", "model"):
        mean[name] = {m: float(np.mean([report[s][name][m] for s in ETH_UCY_SPLITS]))
                      for m in ("ade", "fde")}
    report["mean"] = mean
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for k, v in sorted(mean.items(), key=lambda kv: kv[1]["ade"]):
            print(f"{args.part} mean  {k:<28} {v['ade']:.4f} / {v['fde']:.4f}")
    return 0


def _precision_main(args) -> int:
    report = {}
    if args.data:
        path = args.model or models_dir() / "predictor" / "vehicle.pt"
        model, cfg, cls, _ = load_checkpoint(path)
        ws = load_collect(args.data, "test", cls, cfg.history, cfg.horizon, cfg.edge_radius,
                          cfg.max_neighbours, cfg.neighbour_classes)
        report[str(args.data)] = precision_study(model, ws)
    else:
        for split in ETH_UCY_SPLITS:
            model, cfg, _, _ = load_checkpoint(models_dir() / "predictor" / "eth_ucy"
                                               / f"{split}.pt")
            ws = load_eth_ucy(args.eth_ucy, split, "test", cfg.history, cfg.horizon,
                              cfg.edge_radius, cfg.max_neighbours)
            report[split] = precision_study(model, ws)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for k, r in report.items():
            print(f"{k}: {r['n_windows']} windows; ADE / FDE reference "
                  f"{r['reference']['ade']:.4f} / {r['reference']['fde']:.4f}, fp32 "
                  f"{r['fp32']['ade']:.4f} / {r['fp32']['fde']:.4f}, bf16 "
                  f"{r['bf16']['ade']:.4f} / {r['bf16']['fde']:.4f}; bf16 - fp32 "
                  f"{r['ade_bf16_minus_fp32']:+.5f} +- {r['ade_bf16_minus_fp32_se']:.5f} / "
                  f"{r['fde_bf16_minus_fp32']:+.5f} +- {r['fde_bf16_minus_fp32_se']:.5f} "
                  f"(SE of ADE / FDE {r['ade_se']:.4f} / {r['fde_se']:.4f}); max |bf16 - ref| "
                  f"{r['bf16']['max_abs_vs_reference_m']:.3f} m")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
