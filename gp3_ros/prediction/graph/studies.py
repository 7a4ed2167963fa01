"""Validation studies of the point estimate of a trained model (no retraining).

``python -m gp3_ros.prediction.graph.studies --eth-ucy ROOT --split eth [--part val] [--json]``

On one split's windows (the validation part by default: never choose on test), the ADE / FDE
of the most likely trajectory for each inference-time choice of the existing model:
``component_estimate`` (mode / mean) x ``latent_estimate`` with ``inference_modes`` (the single
most likely z, or the p(z|x)-weighted average of the top 3, 5, 10, 25 z), and a blend
``a * model + (1 - a) * constant velocity``; constant velocity alone for reference. Used to
check whether a cheaper or better point estimate exists (docs/predictor.md, "ETH/UCY").

``python -m gp3_ros.prediction.graph.studies --precision --eth-ucy ROOT`` (the five splits'
test windows with their shipped models) or ``--precision --data DIR [--model vehicle]`` (a
``gp3 collect`` output's test part): the most likely trajectory of ``GraphPredictor``'s fast
path in float32 and with the bf16 decoder recurrence, beside the reference path of model.py
(what ``gp3 eval-predictor`` measures): ADE / FDE of each, and the bf16 - fp32 difference per
window with its standard error (docs/predictor.md "Speed").

``python -m gp3_ros.prediction.graph.studies --combinations --eth-ucy ROOT [--part val]
[--models-dir DIR]``: other combinations of a model's modes (polar mean, direction / length
swaps with constant velocity, blends) on the five splits.

``python -m gp3_ros.prediction.graph.studies --scenes --eth-ucy ROOT`` (or ``--scenes --data
DIR``): the same on whole test scenes through ``GraphPredictor.predict`` (every agent present
at a frame predicted in one call, the run-time path with the native scene-graph inputs), fast
fp32 / bf16 beside the reference path.

``python -m gp3_ros.prediction.graph.studies --gated-blend --eth-ucy ROOT [--json]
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

``python -m gp3_ros.prediction.graph.studies --nested-gate --eth-ucy ROOT --nested-models DIR
[--nested-roots DIR] [--out FILE]``: the same grid chosen per split on nested leave-one-scene-out
folds of the split's own training scenes (:func:`nested_scene_roots`: a sub-model trained
without one of them, scored on it), which, unlike the validation parts (the training scenes'
own), measure what the test measures, a scene the model never saw; then the split's shipped
model on its test scene with its chosen setting, once. Several ``--nested-models`` directories
(and as many ``--models-dir``) make each model an ensemble of seeds, their point estimates
averaged (:func:`ensemble_inputs`). Beside the grid, two blends are fitted on the same folds
(:func:`fit_learned_blend`): one weight per agent, one with an intercept per horizon step, and
one that also weighs the part of the model's departure across the last velocity apart.
``--write-blend DIR`` then writes each split's model with the blend its folds score best
(:mod:`.cv_blend`, checkpoint key ``cv_blend``) as ``DIR/<split>.pt``, which ``gp3
eval-predictor --benchmark eth-ucy --models-dir DIR`` evaluates as any model.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from gp3_ros.prediction.graph.cv_blend import (FEATURES, CVBlend, features, observed_motion,
                                               track_frame)

CHOICES = [("most_likely", 1), ("expected", 3), ("expected", 5), ("expected", 10),
           ("expected", 25)]
BLENDS = [0.0, 0.25, 0.5, 0.75, 0.9, 1.0]


def _errors(xy: np.ndarray, fut: np.ndarray) -> dict[str, float]:
    e = np.linalg.norm(xy - fut, axis=-1)
    return {"ade": float(e.mean()), "fde": float(e[:, -1].mean())}


def point_estimate_study(model, ws, batch_size: int = 1024) -> dict:
    """ADE / FDE per point-estimate choice on the windows ``ws`` (see the module doc)."""
    from gp3_ros.prediction.baselines import ConstantVelocityPredictor, KinematicBaselineConfig
    from gp3_ros.prediction.graph.evaluation import baseline_outputs

    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    cfg0 = model.cfg

    def predict() -> np.ndarray:  # under the model's current cfg (changed in the loop)
        return _reference_xy(model, ws, batch_size)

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


def _reference_xy(model, ws, batch_size: int) -> np.ndarray:
    """Most likely trajectories (N, T, 2) of the reference evaluation path, in batches."""
    import torch

    from gp3_ros.prediction.graph.evaluation import model_outputs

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
    from gp3_ros.prediction.baselines import ConstantVelocityPredictor, KinematicBaselineConfig
    from gp3_ros.prediction.graph.evaluation import baseline_outputs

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
    out = {"n_windows": len(ws), "constant_velocity": _errors(cv, fut),
           "model": _errors(ml, fut), "variants": {}}
    for b in (0.0, 0.25, 0.5, 0.75, 1.0):
        for v_min in (0.0, 0.3, 0.6):
            for a in (0.0, 0.5, 1.0):
                fast = now[:, None] + along + b * across
                slow = a * ml + (1 - a) * cv
                xy = np.where((speed >= max(v_min, 1e-6))[:, None, None], fast, slow)
                out["variants"][f"b={b:.2f} v_min={v_min:.1f} a={a:.1f}"] = _errors(xy, fut)
    return out


def _top_mode_batches(model, ws, batch_size: int):
    """(prepared inputs, top-mode means, sigmas, log-probabilities) of ``model`` (reference
    path, top ``inference_modes`` modes) over the windows ``ws``, ``batch_size`` at a time."""
    import torch

    from gp3_ros.prediction.graph.evaluation import window_tensors

    for s in range(0, len(ws), batch_size):
        t = window_tensors(ws.subset(np.arange(s, min(s + batch_size, len(ws)))))
        inp = model.prepare(t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"],
                            t["nb_class"])
        x = model.encode(inp)
        lpz = torch.log_softmax(model.p_z(x), -1)
        mu, sig, lp = model.top_modes(x, lpz, inp.v_now, model.cfg.inference_modes)
        yield inp, mu, sig, lp


def combination_study(model, ws, batch_size: int = 1024) -> dict:
    """Other combinations of the top ``inference_modes`` modes (local frame, per step): the
    shipped ``expected`` mean; ``polar``: its direction with the probability-weighted mean of
    the modes' distances from the current position (averaging divergent modes shortens the
    mean path; this keeps the length); the model's direction with constant velocity's length
    and the reverse; blends ``a * expected + (1 - a) * CV``. ADE / FDE of each."""
    import torch

    fut = ws.node_xy[:, ws.history:].astype(np.float64)
    outs: dict[str, list] = {}
    cfg = model.cfg
    steps = torch.arange(1, cfg.horizon + 1)[None, :, None] * cfg.dt
    with torch.inference_mode():
        for inp, mu, _, lp in _top_mode_batches(model, ws, batch_size):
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
            "variants": {k: _errors(np.concatenate(v), fut) for k, v in outs.items()}}


def _combinations_main(args) -> int:
    from pathlib import Path

    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy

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


#: the test scene(s) of each ETH/UCY split, by file-name stem (crowds_zara03 and uni_examples are
#: in every split's training part and never a test scene)
ETH_UCY_SCENE_FILES = {"eth": ("biwi_eth",), "hotel": ("biwi_hotel",),
                       "univ": ("students001", "students003"), "zara1": ("crowds_zara01",),
                       "zara2": ("crowds_zara02",)}


def nested_scene_roots(root, out) -> list[tuple[str, str, "Path"]]:
    """Nested leave-one-scene-out folds inside each split's own training scenes, as ETH/UCY
    roots of symbolic links: for split X and each of its four training scenes S,
    ``out/X-S/X/{train,val}`` are X's train / val files without S's, and ``X-S/X/test`` is S's
    train and val files (scene S unseen by a model trained there). Choosing on these folds uses
    only split X's own training and validation data, and measures what X's test measures: a
    scene the model never saw. Returns (split, held-out scene, root) per fold."""
    from pathlib import Path

    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS

    root, out = Path(root).resolve(), Path(out)

    def of_scene(f, scene):
        return any(f.stem == st or f.stem.startswith(st + "_")
                   for st in ETH_UCY_SCENE_FILES[scene])

    folds = []
    for split in ETH_UCY_SPLITS:
        for scene in ETH_UCY_SPLITS:
            if scene == split:
                continue
            fold = out / f"{split}-{scene}" / split
            parts = {"train": [], "val": [], "test": []}
            for part in ("train", "val"):
                for f in sorted((root / split / part).glob("*.txt")):
                    parts["test" if of_scene(f, scene) else part].append(f)
            if not parts["test"]:
                raise ValueError(f"split {split}: no files of scene {scene} in {root / split}")
            for part, files in parts.items():
                d = fold / part
                d.mkdir(parents=True, exist_ok=True)
                for f in files:
                    link = d / f.name
                    if not link.exists():
                        link.symlink_to(f)
            folds.append((split, scene, fold.parent))
    return folds


def gated_blend_inputs(model, ws, batch_size: int = 1024) -> dict[str, np.ndarray]:
    """World-frame shipped point estimate ``xy`` (N, T, 2) (as ``model_outputs``), constant
    velocity ``cv``, the future ``fut`` and the uncertainty measures (N,) at the final step:
    ``sigma_T`` (the total sigma of the estimate: modes' own variance plus their spread, what
    ``combine_modes`` returns), ``spread_T`` (only the p(z|x)-weighted spread of the top modes
    around their mean, per axis), ``mode_sigma_T`` (the most likely mode's own sigma), and
    ``vel`` (N, 2) and ``speed`` (N,), the observed velocity over the last history step (m/s),
    and ``accel`` (N,), the change of velocity over the last two (m/s^2)."""
    import torch

    from gp3_ros.prediction.baselines import ConstantVelocityPredictor, KinematicBaselineConfig
    from gp3_ros.prediction.graph.evaluation import baseline_outputs

    xy, sig_t, spr_t, msig_t = [], [], [], []
    with torch.inference_mode():
        for inp, mu, sig, lp in _top_mode_batches(model, ws, batch_size):
            ml, ml_sig = model.combine_modes(mu, sig, lp)
            w = torch.softmax(lp, -1)  # (B, M)
            mean = (w[..., None, None] * mu).sum(1)
            spread = (w * ((mu[:, :, -1] - mean[:, None, -1]) ** 2).sum(-1) / 2).sum(1)
            xy.append(model.to_world(inp, ml).double().numpy())
            sig_t.append(ml_sig[:, -1].double().numpy())
            spr_t.append(spread.sqrt().double().numpy())
            msig_t.append(sig[:, 0, -1].double().numpy())
    cv = baseline_outputs(ConstantVelocityPredictor(KinematicBaselineConfig(horizon=ws.horizon)),
                          ws, 1, np.random.default_rng(0))["xy"]
    vel, speed, accel = observed_motion(ws.node_xy[:, :ws.history], model.cfg.dt)
    return {"xy": np.concatenate(xy), "cv": cv,
            "fut": ws.node_xy[:, ws.history:].astype(np.float64),
            "vel": vel, "speed": speed, "accel": accel,
            "sigma_T": np.concatenate(sig_t), "spread_T": np.concatenate(spr_t),
            "mode_sigma_T": np.concatenate(msig_t)}


def gated_blend_errors(d: dict, g: dict) -> dict[str, float]:
    """ADE / FDE of the gated blend ``g`` on the inputs ``d`` of :func:`gated_blend_inputs`,
    and the mean weight on the model."""
    w = gate_weight(d[g["measure"]], g, d.get("speed"))
    r = _errors(w[:, None, None] * d["xy"] + (1 - w[:, None, None]) * d["cv"], d["fut"])
    r["mean_w"] = float(w.mean())
    return r


def ensemble_inputs(members: list[dict]) -> dict[str, np.ndarray]:
    """:func:`gated_blend_inputs` of an ensemble from those of its members (models of the same
    split trained with different seeds, on the same windows): the point estimate is the mean
    of the members' ``xy``; ``sigma_T`` adds the members' disagreement at the final step to
    their mean variance; the other spreads are the members' means. One member: itself."""
    if len(members) == 1:
        return members[0]
    xy = np.mean([m["xy"] for m in members], axis=0)
    dis = np.mean([((m["xy"][:, -1] - xy[:, -1]) ** 2).sum(-1) / 2 for m in members], axis=0)
    out = dict(members[0])
    out["xy"] = xy
    out["sigma_T"] = np.sqrt(np.mean([m["sigma_T"] ** 2 for m in members], axis=0) + dis)
    for k in ("spread_T", "mode_sigma_T"):
        out[k] = np.mean([m[k] for m in members], axis=0)
    return out


def ensemble_inputs_of(paths: list, load_windows) -> tuple[dict, int]:
    """Ensemble :func:`gated_blend_inputs` of the checkpoints ``paths`` on the windows that
    ``load_windows(cfg)`` loads (the first member's config; every member must share its
    history, horizon and edge radius), and the window count."""
    from gp3_ros.prediction.checkpoint import load_checkpoint

    members, ws, first = [], None, None
    for path in paths:
        model, cfg, _, _ = load_checkpoint(path)
        key = (cfg.history, cfg.horizon, cfg.edge_radius, cfg.max_neighbours)
        if first is None:
            first, ws = key, load_windows(cfg)
        elif key != first:
            raise ValueError(f"ensemble member {path}: history / horizon / edge radius / "
                             f"max neighbours {key} differ from the first member's {first}")
        members.append(gated_blend_inputs(model.eval(), ws))
    return ensemble_inputs(members), len(ws)


def _mean_over(report: dict, splits, key: str) -> dict[str, float]:
    return {m: float(np.mean([report[s][key][m] for s in splits]))
            for m in report[splits[0]][key]}


def _gated_main(args) -> int:
    """Grid on validation, choice there, test for the chosen setting only (module doc)."""
    from pathlib import Path

    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy

    mdir = Path(args.models_dir) if args.models_dir else models_dir() / "predictor" / "eth_ucy"
    grid = gate_grid()
    models, val = {}, {}
    for split in ETH_UCY_SPLITS:
        model, cfg, _, _ = load_checkpoint(mdir / f"{split}.pt")
        models[split] = (model.eval(), cfg)
        ws = load_eth_ucy(args.eth_ucy, split, "val", cfg.history, cfg.horizon,
                          cfg.edge_radius, cfg.max_neighbours)
        d = gated_blend_inputs(model.eval(), ws)
        r = {"n_windows": len(ws), "constant_velocity": _errors(d["cv"], d["fut"]),
             "shipped": _errors(d["xy"], d["fut"]),
             "uncertainty_median": {m: float(np.median(d[m])) for m in GATE_MEASURES},
             "fixed": {}, "gated": {}}
        for a in FIXED_BLENDS:
            r["fixed"][f"a={a:.2f}"] = _errors(a * d["xy"] + (1 - a) * d["cv"], d["fut"])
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
        d = gated_blend_inputs(model, ws)
        report["test"][split] = {
            "n_windows": len(ws), "constant_velocity": _errors(d["cv"], d["fut"]),
            "shipped": _errors(d["xy"], d["fut"]), "gated": gated_blend_errors(d, chosen),
            "gated_without_speed": gated_blend_errors(d, no_speed["setting"]),
            "fixed": _errors(chosen_fixed * d["xy"] + (1 - chosen_fixed) * d["cv"], d["fut"]),
            "uncertainty_median": {m: float(np.median(d[m])) for m in GATE_MEASURES}}
        print(f"test {split}: {len(ws)} windows", flush=True)
    report["test"]["mean"] = {k: _mean_over(report["test"], ETH_UCY_SPLITS, k)
                              for k in ("constant_velocity", "shipped", "gated",
                                        "gated_without_speed", "fixed")}
    tm = report["test"]["mean"]
    report["target_met"] = bool(tm["gated"]["ade"] < tm["constant_velocity"]["ade"]
                                and tm["gated"]["fde"] < tm["constant_velocity"]["fde"])
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=1) + "\n")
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


#: inputs of the learned blend: the gate's measures, the speed and the model's disagreement with
#: constant velocity at the final step (:mod:`.cv_blend`, which applies a fitted blend)
LEARNED_BLEND_FEATURES = FEATURES


def learned_blend_features(d: dict) -> np.ndarray:
    """(N, F) features of :data:`LEARNED_BLEND_FEATURES` from :func:`gated_blend_inputs`."""
    return features(d["xy"], d["cv"], d["sigma_T"], d["spread_T"], d["mode_sigma_T"],
                    d["speed"], d["accel"])


def fit_learned_blend(folds: list[dict], steps: int = 400, seed: int = 0,
                      per_step: bool = False, axes: bool = False) -> dict:
    """A logistic weight ``w = sigmoid(features . a + b)`` on the model (per agent), fitted on
    ``folds`` (each a :func:`gated_blend_inputs` dict) to minimise the mean over folds of
    ADE / ADE_CV + FDE / FDE_CV, the gate's own score: seven parameters, so a few folds of
    thousands of windows cannot be memorised. Features standardised on the folds.

    ``per_step``: one intercept per horizon step (``b`` of length T, 6 + T parameters), so the
    weight can grow with the horizon: constant velocity is hard to beat at 0.4 s, where the
    model's gain (the speed profile: people slow down) has not yet built up.

    ``axes``: a second weight (``a_across``, ``b_across``) on the part of the model's departure
    from constant velocity across the last observed velocity (:func:`.cv_blend.combine`), so a
    turn the folds do not trust can be dropped while the speed profile is kept."""
    import torch

    torch.manual_seed(seed)
    feats = [learned_blend_features(d) for d in folds]
    allf = np.concatenate(feats)
    mu, sd = allf.mean(0), allf.std(0) + 1e-9
    cv = [_errors(d["cv"], d["fut"]) for d in folds]
    t = []
    for f, d, c in zip(feats, folds, cv):
        dx, df = d["xy"] - d["cv"], d["fut"] - d["cv"]
        if axes:  # (along, across) the last velocity; still agents: +x, one weight (below)
            u, perp, moving = track_frame(d["vel"])
            frame = np.stack([u, perp], 1)  # (N, 2, 2)
            dx, df = np.einsum("nij,ntj->nti", frame, dx), np.einsum("nij,ntj->nti", frame, df)
        else:
            moving = np.zeros(len(f), bool)
        t.append((torch.tensor((f - mu) / sd), torch.tensor(dx), torch.tensor(df),
                  torch.tensor(moving)[:, None], c["ade"], c["fde"]))
    horizon = folds[0]["xy"].shape[1]
    shape = horizon if per_step else ()
    a = torch.zeros(allf.shape[1], dtype=torch.float64, requires_grad=True)
    b = torch.zeros(shape, dtype=torch.float64, requires_grad=True)
    a2 = torch.zeros(allf.shape[1], dtype=torch.float64, requires_grad=axes)
    b2 = torch.zeros(shape, dtype=torch.float64, requires_grad=axes)
    opt = torch.optim.Adam([a, b] + ([a2, b2] if axes else []), lr=0.05)
    for _ in range(steps):
        opt.zero_grad()
        loss = 0.0
        for f, dx, df, moving, ade_cv, fde_cv in t:
            w = torch.sigmoid((f @ a)[:, None] + b)  # (N, 1 or T)
            if axes:
                w2 = torch.where(moving, torch.sigmoid((f @ a2)[:, None] + b2), w)
                w = torch.stack(torch.broadcast_tensors(w, w2), -1)  # (N, 1 or T, 2)
            else:
                w = w[..., None]
            e = (w * dx - df).pow(2).sum(-1).add(1e-12).sqrt()  # (N, T) error of the blend
            loss = loss + e.mean() / ade_cv + e[:, -1].mean() / fde_cv
        (loss / len(t)).backward()
        opt.step()
    out = {"features": list(LEARNED_BLEND_FEATURES), "mean": mu.tolist(), "std": sd.tolist(),
           "a": a.detach().tolist(), "b": b.detach().tolist()}
    if axes:
        out.update(a_across=a2.detach().tolist(), b_across=b2.detach().tolist())
    out["fit_score"] = float(loss.detach()) / len(t)
    return out


def learned_blend_weight(d: dict, params: dict) -> np.ndarray:
    """(N, 1) weight on the model of the learned blend ``params`` (:func:`fit_learned_blend`),
    or (N, T) where it has one intercept per horizon step (along the last velocity where the
    blend weighs the two axes apart)."""
    return CVBlend.from_dict(params, "learned blend", d["xy"].shape[1]).weight(
        learned_blend_features(d))


def learned_blend_xy(d: dict, params: dict) -> np.ndarray:
    """(N, T, 2) the learned blend ``params`` of the model and constant velocity on ``d``."""
    blend = CVBlend.from_dict(params, "learned blend", d["xy"].shape[1])
    return blend.blend(d["xy"], d["cv"], learned_blend_features(d), d.get("vel"))


def learned_blend_errors(d: dict, params: dict) -> dict[str, float]:
    """ADE / FDE of the fitted learned blend on ``d``, and its mean weight on the model
    (along the last velocity where the blend weighs the two axes apart)."""
    blend = CVBlend.from_dict(params, "learned blend", d["xy"].shape[1])
    feats = learned_blend_features(d)
    r = _errors(blend.blend(d["xy"], d["cv"], feats, d.get("vel")), d["fut"])
    r["mean_w"] = float(blend.weight(feats).mean())
    return r


#: the learned blends the nested protocol fits on each split's folds; ``--write-blend`` ships
#: the one with the lowest fold score
BLEND_KINDS = ("learned_blend", "per_step_blend", "per_step_axes_blend")


def _fold_score(rows: list[dict], cv_rows: list[dict]) -> float:
    """Mean over folds of ADE / ADE_CV + FDE / FDE_CV (2 = constant velocity)."""
    return float(np.mean([r["ade"] / c["ade"] + r["fde"] / c["fde"]
                          for r, c in zip(rows, cv_rows)]))


def _nested_main(args) -> int:
    """The gated blend chosen per split on nested leave-one-scene-out folds of its own training
    scenes (:func:`nested_scene_roots`; sub-models ``--nested-models DIR/<split>-<scene>.pt``),
    then the split's shipped model on its test scene with that setting, once."""
    from pathlib import Path

    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy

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
        fold_rows, cv_rows, fixed_rows, fold_info = {gate_name(g): [] for g in grid}, [], {
            a: [] for a in FIXED_BLENDS}, []
        shipped_rows, fold_inputs = [], []
        for sp, scene, root in folds:
            if sp != split:
                continue
            paths = [m / f"{split}-{scene}.pt" for m in nested]
            for path in paths:
                if not path.is_file():
                    raise FileNotFoundError(f"nested sub-model {path} is missing (train it with "
                                            f"gp3 train-predictor --eth-ucy {root} --split "
                                            f"{split})")
            d, n_windows = ensemble_inputs_of(paths, lambda cfg: load_eth_ucy(
                root, split, "test", cfg.history, cfg.horizon, cfg.edge_radius,
                cfg.max_neighbours))
            fold_inputs.append(d)
            cv_rows.append(_errors(d["cv"], d["fut"]))
            shipped_rows.append(_errors(d["xy"], d["fut"]))
            for g in grid:
                fold_rows[gate_name(g)].append(gated_blend_errors(d, g))
            for a in FIXED_BLENDS:
                fixed_rows[a].append(_errors(a * d["xy"] + (1 - a) * d["cv"], d["fut"]))
            fold_info.append({"held_out_scene": scene, "n_windows": n_windows,
                              "constant_velocity": cv_rows[-1], "model": shipped_rows[-1]})
            print(f"{split}: fold without {scene}, {n_windows} windows", flush=True)
        ranked = sorted(({"setting": g, "name": gate_name(g),
                          "score": _fold_score(fold_rows[gate_name(g)], cv_rows)}
                         for g in grid), key=lambda r: r["score"])
        fixed = sorted(({"a": a, "score": _fold_score(fixed_rows[a], cv_rows)}
                        for a in FIXED_BLENDS), key=lambda r: r["score"])
        chosen = ranked[0]["setting"]
        learned = fit_learned_blend(fold_inputs)
        per_step = fit_learned_blend(fold_inputs, per_step=True)
        axes = fit_learned_blend(fold_inputs, per_step=True, axes=True)
        del fold_inputs
        d, n_windows = ensemble_inputs_of(
            [m / f"{split}.pt" for m in mdirs], lambda cfg: load_eth_ucy(
                args.eth_ucy, split, "test", cfg.history, cfg.horizon, cfg.edge_radius,
                cfg.max_neighbours))
        a = fixed[0]["a"]
        report["splits"][split] = {
            "folds": fold_info, "nested_score": {
                "constant_velocity": 2.0, "model": _fold_score(shipped_rows, cv_rows),
                "chosen": ranked[0]["score"], "fixed": fixed[0]["score"],
                "learned_blend_fit": learned["fit_score"],
                "per_step_blend_fit": per_step["fit_score"],
                "per_step_axes_blend_fit": axes["fit_score"]},
            "learned_blend": learned, "per_step_blend": per_step, "per_step_axes_blend": axes,
            "chosen": chosen, "chosen_name": ranked[0]["name"], "ranked": ranked[:10],
            "chosen_fixed_blend": a,
            "test": {"n_windows": n_windows, "constant_velocity": _errors(d["cv"], d["fut"]),
                     "shipped": _errors(d["xy"], d["fut"]),
                     "gated": gated_blend_errors(d, chosen),
                     "learned_blend": learned_blend_errors(d, learned),
                     "per_step_blend": learned_blend_errors(d, per_step),
                     "per_step_axes_blend": learned_blend_errors(d, axes),
                     "fixed": _errors(a * d["xy"] + (1 - a) * d["cv"], d["fut"])}}
        if args.write_blend:  # the split's model with the blend its folds score best
            from gp3_ros.prediction.checkpoint import save_with_cv_blend

            kind = min(BLEND_KINDS, key=lambda k: report["splits"][split][k]["fit_score"])
            dst = Path(args.write_blend) / f"{split}.pt"
            dst.parent.mkdir(parents=True, exist_ok=True)
            save_with_cv_blend(mdirs[0] / f"{split}.pt", dst, report["splits"][split][kind], {
                "kind": kind, "fold_score": report["splits"][split][kind]["fit_score"],
                "fitted_on": f"nested leave-one-scene-out folds of {split}'s training scenes "
                             f"(sub-models {nested[0]}), never its test scene",
                "command": "python -m gp3_ros.prediction.graph.studies --nested-gate "
                           "--write-blend DIR (docs/predictor.md)"})
            report["splits"][split]["written_blend"] = {"kind": kind, "path": str(dst)}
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
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(report, indent=1) + "\n")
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
    import torch

    from gp3_ros.prediction.graph.evaluation import window_tensors
    from gp3_ros.prediction.graph.fast import FastInference, decode_joint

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
    res = {"n_windows": len(ws), "reference": _errors(ref, fut)}
    per = {}
    for prec in ("fp32", "bf16"):
        xy = fast_path_xy(model, ws, prec, batch_size)
        res[prec] = _errors(xy, fut)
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
    import torch

    from gp3_ros.prediction.graph import load_predictor_config
    from gp3_ros.prediction.graph.predictor import GraphPredictor
    from gp3_ros.prediction.interface import AgentHistories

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
    from gp3_ros.prediction.datasets import CLASS_IDS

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
    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.datasets import (ETH_UCY_SPLITS, episode_dirs, eth_ucy_files,
                                             read_episode, read_eth_ucy_file)
    from gp3_ros.prediction.graph.predictor import ModelRunner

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
    import torch

    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy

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
    ap.add_argument("--write-blend", metavar="DIR", help="with --nested-gate (one member): "
                    "write each split's model with the blend its folds score best (per agent "
                    "or per step) as DIR/<split>.pt, what gp3 eval-predictor --models-dir DIR "
                    "then evaluates")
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
        if args.write_blend and len(args.nested_models) > 1:
            ap.error("--write-blend writes one checkpoint per split: give one --nested-models "
                     f"directory, not {len(args.nested_models)} (an ensemble)")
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
    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy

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
    from gp3_ros.core.paths import models_dir
    from gp3_ros.prediction.checkpoint import load_checkpoint
    from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_collect, load_eth_ucy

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
