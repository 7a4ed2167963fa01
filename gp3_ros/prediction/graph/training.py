"""Training loop of the graph predictor (paper: Adam, lr 1e-3 x 0.9999 per step, floor 1e-5).

Files, for ``--out CKPT`` (e.g. ``models/predictor/vehicle.pt``):

- ``CKPT``: the selected model (best validation ``selection_metric``; the last one when there
  is no validation set). Small: weights, config and metadata only.
- ``CKPT.train.pt``: the resumable state (model, optimizer, step, best so far), written every
  ``checkpoint_every`` steps, at the end, and on Ctrl-C; ``--resume`` continues from it.
- ``<CKPT without suffix>_tb/``: TensorBoard logs (loss, NLL, KL, KL weight, lr, validation).

Every write is atomic (:func:`~gp3_ros.prediction.checkpoint.save_checkpoint`). Batches are drawn
with a generator seeded by ``(seed, step)``, so a resumed run draws the same batches as an
uninterrupted one.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np
import torch

from gp3_ros.core.config import to_dict
from gp3_ros.core.console import progress
from gp3_ros.core.errors import InputError
from gp3_ros.prediction.checkpoint import read_checkpoint, save_checkpoint
from gp3_ros.prediction.datasets import WindowSet
from gp3_ros.prediction.graph.config import ModelConfig, TrainConfig
from gp3_ros.prediction.graph.evaluation import evaluate, window_tensors
from gp3_ros.prediction.graph.model import GraphTrajectron


def train_state_path(out: Path) -> Path:
    return out.with_name(out.name + ".train.pt")


def tensorboard_dir(out: Path) -> Path:
    return out.with_name(out.stem + "_tb")


def kl_weight(tc: TrainConfig, step: int) -> float:
    s = 1.0 / (1.0 + math.exp(-(step - tc.kl_anneal_center) / tc.kl_anneal_width))
    return tc.kl_weight_start + (tc.kl_weight_end - tc.kl_weight_start) * s


def learning_rate(tc: TrainConfig, step: int) -> float:
    return max(tc.lr * tc.lr_decay ** step, tc.lr_min)


def rotate_batch(b: dict[str, torch.Tensor], angle: torch.Tensor) -> dict[str, torch.Tensor]:
    """Rotate every window about its target's current position (augmentation)."""
    c, s = torch.cos(angle), torch.sin(angle)
    r = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)  # (B, 2, 2)
    return transform_batch(b, r)


def transform_batch(b: dict[str, torch.Tensor], r: torch.Tensor) -> dict[str, torch.Tensor]:
    """Apply the linear map ``r`` (B, 2, 2) to every window about its target's current
    position (rotation, scale, mirror augmentation); invalid neighbour steps stay zero."""
    o = b["node_xy"][:, -1:]

    def rot(x, origin):
        shp = x.shape
        flat = x.reshape(shp[0], -1, 2) - origin
        return (torch.einsum("bij,bnj->bni", r, flat) + origin).reshape(shp)

    out = dict(b)
    out["node_xy"] = rot(b["node_xy"], o)
    out["fut_xy"] = rot(b["fut_xy"], o)
    out["nb_xy"] = rot(b["nb_xy"], o) * b["nb_valid"][..., None]
    return out


def augment_batch(tc: TrainConfig, b: dict[str, torch.Tensor],
                  rng: np.random.Generator) -> dict[str, torch.Tensor]:
    """The training augmentation of one batch: a random rotation (``augment_rotation``), then a
    log-uniform scale in [1/a, a] (``augment_scale``) and a mirror with probability 0.5
    (``augment_mirror``), each about the target's current position. The draws come from
    ``rng`` in that order, the later ones only when enabled, so a configuration without scale
    and mirror draws the same batches as before those keys existed."""
    n = b["node_xy"].shape[0]
    r = None
    if tc.augment_rotation:
        angle = torch.from_numpy(rng.uniform(-math.pi, math.pi, n)).float()
        c, s = torch.cos(angle), torch.sin(angle)
        r = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)
    if tc.augment_scale > 1.0 or tc.augment_mirror:
        m = torch.eye(2).repeat(n, 1, 1)
        if tc.augment_scale > 1.0:
            la = math.log(tc.augment_scale)
            m = m * torch.from_numpy(np.exp(rng.uniform(-la, la, n))).float()[:, None, None]
        if tc.augment_mirror:
            flip = torch.from_numpy(rng.random(n) < 0.5)
            m[:, 1, 1] = torch.where(flip, -m[:, 1, 1], m[:, 1, 1])
        r = m if r is None else torch.bmm(r, m)
    return b if r is None else transform_batch(b, r)


def train(agent_class: str, mc: ModelConfig, tc: TrainConfig, train_ws: WindowSet,
          val_ws: WindowSet | None, out: str | Path, steps: int | None = None, seed: int = 0,
          resume: bool = False, meta: dict | None = None, show_progress: bool = True,
          tensorboard: bool = True, log=print) -> dict:
    """Train and write the checkpoints; returns a summary dict (steps, best validation...)."""
    out = Path(out)
    steps = int(steps if steps is not None else tc.steps)
    if len(train_ws) == 0:
        raise InputError("training set has no windows (no agent with a full history and future)")
    if train_ws.history != mc.history or train_ws.horizon != mc.horizon:
        raise InputError(f"windows are {train_ws.history}->{train_ws.horizon} steps, the model "
                         f"expects {mc.history}->{mc.horizon}")
    torch.manual_seed(seed)
    net = GraphTrajectron(mc)  # the optimised weights
    model = GraphTrajectron(mc)  # what is validated and saved: the EMA of ``net`` (or a copy)
    model.load_state_dict(net.state_dict())
    opt = torch.optim.Adam(net.parameters(), lr=tc.lr)
    ema_p = list(model.parameters())
    net_p = list(net.parameters())
    start, best, best_step = 0, math.inf, -1
    history: list[dict] = []
    state_path = train_state_path(out)
    if resume:
        if not state_path.is_file():
            raise InputError(f"--resume: no training state {state_path}")
        st = read_checkpoint(state_path)
        if st["config"] != to_dict(mc):
            raise InputError(f"--resume: {state_path} was trained with a different model config")
        model.load_state_dict(st["state_dict"])
        net.load_state_dict(st["net_state_dict"])
        opt.load_state_dict(st["optimizer"])
        ts = st["train_state"]
        start, best, best_step = int(ts["step"]), float(ts["best"]), int(ts["best_step"])
        history = list(ts.get("history", []))
        log(f"resuming at step {start} (best {tc.selection_metric} {best:.4f} at {best_step})")
    data = window_tensors(train_ws)
    n = len(train_ws)
    val = None
    if val_ws is not None and len(val_ws):
        vi = np.random.default_rng(seed + 7).permutation(len(val_ws))[:tc.val_max_windows]
        val = val_ws.subset(np.sort(vi))
    writer = None
    if tensorboard:
        # tensorboard: loaded on first use, not when this module is imported
        from torch.utils.tensorboard import SummaryWriter

        writer = SummaryWriter(log_dir=str(tensorboard_dir(out)), purge_step=start or None)
    base_meta = {"class": agent_class, "seed": seed, "total_steps": steps, "n_train_windows": n,
                 "n_val_windows": 0 if val is None else len(val), **(meta or {})}

    def save_state(step: int) -> None:
        ts = {"step": step, "best": best, "best_step": best_step, "history": history,
              "seed": seed, "steps": steps}
        save_checkpoint(state_path, agent_class, mc, model, {**base_meta, "step": step},
                        extra={"optimizer": opt.state_dict(), "train_state": ts,
                               "net_state_dict": {k: v.detach().clone()
                                                  for k, v in net.state_dict().items()}})

    def validate(step: int) -> None:
        nonlocal best, best_step
        metric = tc.selection_metric
        model.eval()
        r = evaluate(model, val, samples=20, seed=seed, baselines=False,
                     with_nll=(metric == "nll"), with_samples=(metric == "min_ade_20"))["model"]
        score = r[metric]
        history.append({"step": step, **{k: r[k] for k in r if k != "per_step"}})
        if writer:
            for k, v in r.items():
                if k != "per_step":
                    writer.add_scalar(f"val/{k}", v, step)
        if score < best:
            best, best_step = score, step
            save_checkpoint(out, agent_class, mc, model,
                            {**base_meta, "step": step, "selected_on": f"val {metric}",
                             "val": {k: r[k] for k in r if k != "per_step"}})
        log(f"step {step}: val {metric} {score:.4f} (best {best:.4f} at {best_step})")

    net.train()
    t0 = time.time()
    bar = progress(range(start, steps), desc=f"train {agent_class}", total=steps - start,
                   disable=not show_progress)
    step = start
    try:
        log(f"training from step {start}")  # the loop is running: an interrupt now saves
        for step in bar:
            rng = np.random.default_rng([seed, step])
            torch.manual_seed(seed * 1_000_003 + step)
            idx = torch.from_numpy(rng.integers(0, n, tc.batch_size))
            b = {k: v[idx] for k, v in data.items()}
            b = augment_batch(tc, b, rng)
            lr = learning_rate(tc, step)
            for g in opt.param_groups:
                g["lr"] = lr
            beta = kl_weight(tc, step)
            inp = net.prepare(b["node_xy"], b["node_valid"], b["nb_xy"], b["nb_valid"],
                              b["nb_class"])
            loss, stats = net.loss(inp, b["fut_xy"], beta, tc.kl_free_nats, tc.log_prob_max,
                                     tc.gumbel_temperature, tc.l2_weight)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if tc.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(net.parameters(), tc.grad_clip)
            opt.step()
            with torch.no_grad():
                d = tc.ema_decay if tc.ema_decay > 0 else 0.0
                d = min(d, (1.0 + step) / (10.0 + step))  # warm-up: early EMA follows closely
                torch._foreach_mul_(ema_p, d)
                torch._foreach_add_(ema_p, net_p, alpha=1.0 - d)
            if writer and step % 20 == 0:
                for k, v in stats.items():
                    writer.add_scalar(f"train/{k}", v, step)
                writer.add_scalar("train/kl_weight", beta, step)
                writer.add_scalar("train/lr", lr, step)
            if hasattr(bar, "set_postfix") and step % 20 == 0:
                bar.set_postfix(loss=f"{stats['loss']:.3f}", kl=f"{stats['kl']:.3f}")
            done = step + 1
            if val is not None and (done % tc.val_every == 0 or done == steps):
                validate(done)
            if done % tc.checkpoint_every == 0:
                save_state(done)
        step = steps
    except KeyboardInterrupt:
        save_state(step)
        log(f"interrupted at step {step}: state saved to {state_path} (continue with --resume)")
        raise
    finally:
        if writer:
            writer.close()
    save_state(steps)
    if val is None:
        save_checkpoint(out, agent_class, mc, model, {**base_meta, "step": steps,
                                                      "selected_on": "last step"})
    return {"steps": steps, "best": best, "best_step": best_step, "seconds": time.time() - t0,
            "history": history}
