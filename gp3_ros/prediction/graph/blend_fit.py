"""Fitting a checkpoint's blend with constant velocity (``cv_blend``) on nested folds: the body
of ``gp3 fit-blend``, which writes the shipped ETH/UCY models' blends.

For each ETH/UCY split the blend is fitted on nested leave-one-scene-out folds of the split's own
training scenes (:func:`nested_scene_roots`: a sub-model trained without one of them, scored on
it), so choosing it measures what the split's test measures, a scene the model never saw, and
never touches the test scene. Three blends are fitted on the same folds (:data:`BLEND_KINDS`:
one weight per agent, one intercept per horizon step, and the along / across blend of
:mod:`.cv_blend`); the one with the lowest fold score is written into a copy of the split's model
(:func:`gp3_ros.prediction.checkpoint.save_with_cv_blend`), which ``gp3 eval-predictor
--benchmark eth-ucy --models-dir DIR`` then evaluates as any model. The report also gives each
blend's figures on the test scene (evaluated once, never used to choose).

Torch is imported at module level: this module runs models (the CLI imports it inside ``run``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from gp3_ros.core.errors import InputError
from gp3_ros.prediction.baselines import ConstantVelocityPredictor, KinematicBaselineConfig
from gp3_ros.prediction.checkpoint import load_checkpoint, save_with_cv_blend
from gp3_ros.prediction.datasets import ETH_UCY_SPLITS, load_eth_ucy
from gp3_ros.prediction.graph.cv_blend import (FEATURES, CVBlend, features, observed_motion,
                                               track_frame)
from gp3_ros.prediction.graph.evaluation import baseline_outputs, window_tensors

#: the test scene(s) of each ETH/UCY split, by file-name stem (crowds_zara03 and uni_examples are
#: in every split's training part and never a test scene)
ETH_UCY_SCENE_FILES = {"eth": ("biwi_eth",), "hotel": ("biwi_hotel",),
                       "univ": ("students001", "students003"), "zara1": ("crowds_zara01",),
                       "zara2": ("crowds_zara02",)}

#: the blends fitted on each split's folds; the one with the lowest fold score is written
BLEND_KINDS = ("learned_blend", "per_step_blend", "per_step_axes_blend")

#: inputs of the learned blend (:mod:`.cv_blend`, which applies a fitted blend)
LEARNED_BLEND_FEATURES = FEATURES


def ade_fde(xy: np.ndarray, fut: np.ndarray) -> dict[str, float]:
    """ADE / FDE of trajectories ``xy`` against the future ``fut`` (both (N, T, 2))."""
    e = np.linalg.norm(xy - fut, axis=-1)
    return {"ade": float(e.mean()), "fde": float(e[:, -1].mean())}


def fold_score(rows: list[dict], cv_rows: list[dict]) -> float:
    """Mean over folds of ADE / ADE_CV + FDE / FDE_CV (2 = constant velocity)."""
    return float(np.mean([r["ade"] / c["ade"] + r["fde"] / c["fde"]
                          for r, c in zip(rows, cv_rows)]))


def nested_scene_roots(root, out) -> list[tuple[str, str, Path]]:
    """Nested leave-one-scene-out folds inside each split's own training scenes, as ETH/UCY
    roots of symbolic links: for split X and each of its four training scenes S,
    ``out/X-S/X/{train,val}`` are X's train / val files without S's, and ``X-S/X/test`` is S's
    train and val files (scene S unseen by a model trained there). Choosing on these folds uses
    only split X's own training and validation data, and measures what X's test measures: a
    scene the model never saw. Returns (split, held-out scene, root) per fold."""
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
                raise InputError(f"--eth-ucy {root}: split {split} has no files of scene "
                                 f"{scene} in {root / split}/{{train,val}}")
            for part, files in parts.items():
                d = fold / part
                d.mkdir(parents=True, exist_ok=True)
                for f in files:
                    link = d / f.name
                    if not link.exists():
                        link.symlink_to(f)
            folds.append((split, scene, fold.parent))
    return folds


def top_mode_batches(model, ws, batch_size: int):
    """(prepared inputs, top-mode means, sigmas, log-probabilities) of ``model`` (reference
    path, top ``inference_modes`` modes) over the windows ``ws``, ``batch_size`` at a time."""
    for s in range(0, len(ws), batch_size):
        t = window_tensors(ws.subset(np.arange(s, min(s + batch_size, len(ws)))))
        inp = model.prepare(t["node_xy"], t["node_valid"], t["nb_xy"], t["nb_valid"],
                            t["nb_class"])
        x = model.encode(inp)
        lpz = torch.log_softmax(model.p_z(x), -1)
        mu, sig, lp = model.top_modes(x, lpz, inp.v_now, model.cfg.inference_modes)
        yield inp, mu, sig, lp


def blend_inputs(model, ws, batch_size: int = 1024) -> dict[str, np.ndarray]:
    """What a blend is fitted and scored on, from the model's own outputs (no ``cv_blend``
    applied): the world-frame most likely trajectory ``xy`` (N, T, 2) (as ``model_outputs``),
    constant velocity ``cv``, the future ``fut`` and the uncertainty measures (N,) at the final
    step: ``sigma_T`` (the total sigma of the estimate: modes' own variance plus their spread,
    what ``combine_modes`` returns), ``spread_T`` (only the p(z|x)-weighted spread of the top
    modes around their mean, per axis), ``mode_sigma_T`` (the most likely mode's own sigma), and
    ``vel`` (N, 2) and ``speed`` (N,), the observed velocity over the last history step (m/s),
    and ``accel`` (N,), the change of velocity over the last two (m/s^2)."""
    xy, sig_t, spr_t, msig_t = [], [], [], []
    with torch.inference_mode():
        for inp, mu, sig, lp in top_mode_batches(model, ws, batch_size):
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


def ensemble_inputs(members: list[dict]) -> dict[str, np.ndarray]:
    """:func:`blend_inputs` of an ensemble from those of its members (models of the same split
    trained with different seeds, on the same windows): the point estimate is the mean of the
    members' ``xy``; ``sigma_T`` adds the members' disagreement at the final step to their mean
    variance; the other spreads are the members' means. One member: itself."""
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


def ensemble_inputs_of(paths: list, load_windows: Callable) -> tuple[dict, int]:
    """Ensemble :func:`blend_inputs` of the checkpoints ``paths`` on the windows that
    ``load_windows(cfg)`` loads (the first member's config; every member must share its
    history, horizon and edge radius), and the window count."""
    members, ws, first = [], None, None
    for path in paths:
        model, cfg, _, _ = load_checkpoint(path)
        key = (cfg.history, cfg.horizon, cfg.edge_radius, cfg.max_neighbours)
        if first is None:
            first, ws = key, load_windows(cfg)
        elif key != first:
            raise InputError(f"ensemble member {path}: history / horizon / edge radius / "
                             f"max neighbours {key} differ from the first member's {first}")
        members.append(blend_inputs(model.eval(), ws))
    return ensemble_inputs(members), len(ws)


def learned_blend_features(d: dict) -> np.ndarray:
    """(N, F) features of :data:`LEARNED_BLEND_FEATURES` from :func:`blend_inputs`."""
    return features(d["xy"], d["cv"], d["sigma_T"], d["spread_T"], d["mode_sigma_T"],
                    d["speed"], d["accel"])


def fit_learned_blend(folds: list[dict], steps: int = 400, seed: int = 0,
                      per_step: bool = False, axes: bool = False) -> dict:
    """A logistic weight ``w = sigmoid(features . a + b)`` on the model (per agent), fitted on
    ``folds`` (each a :func:`blend_inputs` dict) to minimise the mean over folds of
    ADE / ADE_CV + FDE / FDE_CV: seven parameters, so a few folds of thousands of windows cannot
    be memorised. Features standardised on the folds.

    ``per_step``: one intercept per horizon step (``b`` of length T, 6 + T parameters), so the
    weight can grow with the horizon: constant velocity is hard to beat at 0.4 s, where the
    model's gain (the speed profile: people slow down) has not yet built up.

    ``axes``: a second weight (``a_across``, ``b_across``) on the part of the model's departure
    from constant velocity across the last observed velocity (:func:`.cv_blend.combine`), so a
    turn the folds do not trust can be dropped while the speed profile is kept."""
    torch.manual_seed(seed)
    feats = [learned_blend_features(d) for d in folds]
    allf = np.concatenate(feats)
    mu, sd = allf.mean(0), allf.std(0) + 1e-9
    cv = [ade_fde(d["cv"], d["fut"]) for d in folds]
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
    r = ade_fde(blend.blend(d["xy"], d["cv"], feats, d.get("vel")), d["fut"])
    r["mean_w"] = float(blend.weight(feats).mean())
    return r


def fit_split_blends(fold_inputs: list[dict], steps: int = 400) -> dict[str, dict]:
    """The three :data:`BLEND_KINDS` fitted on one split's folds."""
    return {"learned_blend": fit_learned_blend(fold_inputs, steps),
            "per_step_blend": fit_learned_blend(fold_inputs, steps, per_step=True),
            "per_step_axes_blend": fit_learned_blend(fold_inputs, steps, per_step=True,
                                                     axes=True)}


def best_blend_kind(blends: dict[str, dict]) -> str:
    """The kind with the lowest fold score (the first of :data:`BLEND_KINDS` on a tie)."""
    return min(BLEND_KINDS, key=lambda k: blends[k]["fit_score"])


def nested_fold_inputs(eth_ucy, split: str, folds, nested_dirs: list[Path],
                       log: Callable[[str], None] = lambda s: None
                       ) -> tuple[list[dict], list[dict]]:
    """(:func:`blend_inputs` of each of ``split``'s folds, from its sub-models
    ``<dir>/<split>-<scene>.pt`` (several dirs: an ensemble), per-fold figures)."""
    inputs, info = [], []
    for sp, scene, root in folds:
        if sp != split:
            continue
        paths = [Path(m) / f"{split}-{scene}.pt" for m in nested_dirs]
        for path in paths:
            if not path.is_file():
                raise InputError(f"--nested-models: sub-model {path} is missing (train it with "
                                 f"gp3 train-predictor --eth-ucy {root} --split {split})")
        d, n_windows = ensemble_inputs_of(paths, lambda cfg: load_eth_ucy(
            root, split, "test", cfg.history, cfg.horizon, cfg.edge_radius, cfg.max_neighbours))
        inputs.append(d)
        info.append({"held_out_scene": scene, "n_windows": n_windows,
                     "constant_velocity": ade_fde(d["cv"], d["fut"]),
                     "model": ade_fde(d["xy"], d["fut"])})
        log(f"{split}: fold without {scene}, {n_windows} windows")
    return inputs, info


def split_test_inputs(eth_ucy, split: str, model_dirs: list[Path]) -> tuple[dict, int]:
    """:func:`blend_inputs` of ``split``'s models ``<dir>/<split>.pt`` on its test scene."""
    return ensemble_inputs_of([Path(m) / f"{split}.pt" for m in model_dirs],
                              lambda cfg: load_eth_ucy(eth_ucy, split, "test", cfg.history,
                                                       cfg.horizon, cfg.edge_radius,
                                                       cfg.max_neighbours))


def check_fold_horizons(models_dir: Path, nested_models: Path, folds) -> None:
    """Every present sub-model predicts its split model's horizon: a blend's intercepts are
    per step, and one fitted on 7-step folds would be written silently into a 12-step model
    where it has a single intercept. Checked before anything is fitted or written."""
    for split in ETH_UCY_SPLITS:
        want = load_checkpoint(models_dir / f"{split}.pt")[1].horizon
        for sp, scene, _ in folds:
            sub = nested_models / f"{split}-{scene}.pt"
            if sp != split or not sub.is_file():
                continue
            got = load_checkpoint(sub)[1].horizon
            if got != want:
                raise InputError(f"--nested-models: sub-model {sub} predicts {got} steps, the "
                                 f"split model {models_dir / f'{split}.pt'} {want}")


def fit_blends(eth_ucy, nested_models, models_dir, out_dir, nested_roots=None,
               steps: int = 400, command: str = "gp3 fit-blend",
               log: Callable[[str], None] = lambda s: None) -> dict:
    """For each ETH/UCY split: fit the :data:`BLEND_KINDS` on its nested folds (sub-models in
    ``nested_models``), write ``models_dir/<split>.pt`` with the best one as
    ``out_dir/<split>.pt``, and score every blend on the test scene (module doc). Returns the
    report (per split: the folds, each blend's parameters and fold score, the written kind and
    path, and the test figures; the mean over the splits)."""
    nested_models, models_dir, out_dir = Path(nested_models), Path(models_dir), Path(out_dir)
    roots = Path(nested_roots) if nested_roots else nested_models / "roots"
    for split in ETH_UCY_SPLITS:
        if not (models_dir / f"{split}.pt").is_file():
            raise InputError(f"--models-dir {models_dir}: {split}.pt is missing")
    folds = nested_scene_roots(eth_ucy, roots)
    check_fold_horizons(models_dir, nested_models, folds)
    report = {"selection": "per split: the blend with the smallest mean, over the four nested "
                           "folds of its training scenes, of ADE / ADE_CV + FDE / FDE_CV; the "
                           "split's test scene is not used while fitting or choosing",
              "splits": {}}
    out_dir.mkdir(parents=True, exist_ok=True)
    for split in ETH_UCY_SPLITS:
        fold_inputs, fold_info = nested_fold_inputs(eth_ucy, split, folds, [nested_models],
                                                    log)
        cv_rows = [f["constant_velocity"] for f in fold_info]
        blends = fit_split_blends(fold_inputs, steps)
        model_score = fold_score([f["model"] for f in fold_info], cv_rows)
        del fold_inputs
        kind = best_blend_kind(blends)
        dst = out_dir / f"{split}.pt"
        save_with_cv_blend(models_dir / f"{split}.pt", dst, blends[kind], {
            "kind": kind, "fold_score": blends[kind]["fit_score"],
            "fitted_on": f"nested leave-one-scene-out folds of {split}'s training scenes "
                         f"(sub-models {nested_models}), never its test scene",
            "command": command})
        d, n_windows = split_test_inputs(eth_ucy, split, [models_dir])
        test = {"n_windows": n_windows, "constant_velocity": ade_fde(d["cv"], d["fut"]),
                "model": ade_fde(d["xy"], d["fut"])}
        test.update({k: learned_blend_errors(d, blends[k]) for k in BLEND_KINDS})
        report["splits"][split] = {
            "folds": fold_info, **blends,
            "fold_score": {"constant_velocity": 2.0, "model": model_score,
                           **{k: blends[k]["fit_score"] for k in BLEND_KINDS}},
            "written_blend": {"kind": kind, "path": str(dst)}, "test": test}
        log(f"{split}: wrote {dst} with {kind} (fold score {blends[kind]['fit_score']:.4f}, "
            f"model alone {model_score:.4f}, constant velocity 2)")
    keys = ("constant_velocity", "model") + BLEND_KINDS
    report["test_mean"] = {k: {m: float(np.mean([report["splits"][s]["test"][k][m]
                                                 for s in ETH_UCY_SPLITS]))
                               for m in ("ade", "fde")} for k in keys}
    report["test_mean"]["written"] = {m: float(np.mean([
        report["splits"][s]["test"][report["splits"][s]["written_blend"]["kind"]][m]
        for s in ETH_UCY_SPLITS])) for m in ("ade", "fde")}
    return report
