"""``gp3 bench train``: what a training run costs on this machine.

- ``collect_steps_per_s``: environment steps per second while collecting as the trainer does
  (vector env of ``--n-envs`` workers, full 21-channel observation with the learned predictor at
  its cadence, the policy sampling actions in the learner process);
- ``update_samples_per_s``: samples per second through one PPO minibatch update (forward,
  backward, Adam) with the shipped settings (channels_last + bf16 autocast), next to the same in
  fp32 / default layout (``update_samples_per_s_fp32_nchw``) to show the lever on this CPU;
- ``policy_ms``: one observation through the policy (deterministic action) on one core;
- ``ppo_steps_per_s``: whole PPO updates (collection + update) through the trainer itself, with
  a training profile's settings (default ``cpu-ppo-kl-big``, the long-run profile: 4 workers x
  2,048 steps, minibatch 256, the KL stop, one learner thread) from the shipped model, over
  ``--updates`` updates (>= 2): the figure is the steady state (updates after the first, whose
  rollout cannot overlap an update, and, after a warm start, is a value-only update of every
  epoch), with ``collect_only_steps_per_s`` (the first rollout, alone), ``update_only_steps_per_s``
  (env steps per second of update time, steady updates), each update's ``collect_s_each`` /
  ``update_s_each``, and ``overlap_bound_steps_per_s``: the pace of the slower of the two when
  both run at once, each on its own core (the floor of the update time per step with
  overlap). ``--no-ppo`` skips it.
Reports, never asserts. Other processes sharing the cores change every figure: compare figures of
one run with each other.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from gp3_ros.benchmarks.report import add_report_args, finish
from gp3_ros.cli.common import positive_int
from gp3_ros.core.cpu import bf16_native


def register(sub) -> None:
    p = sub.add_parser("train", help="training throughput: collection, update, policy inference",
                       description=__doc__.split("\n\n")[0])
    p.add_argument("--n-envs", type=positive_int, default=2, help="collection workers (default 2)")
    p.add_argument("--steps", type=positive_int, default=200,
                   help="timed collection steps per worker (default 200)")
    p.add_argument("--batch", type=positive_int, default=64,
                   help="update minibatch size (default 64)")
    p.add_argument("--threads", type=positive_int, default=1,
                   help="learner threads for the update (default 1)")
    p.add_argument("--prediction", choices=["graph", "cv", "none"], default="graph",
                   help="O_f during collection (default graph)")
    p.add_argument("--town", default="town01", help="collection town (default town01)")
    p.add_argument("--no-ppo", action="store_true", help="skip the whole-update measurement")
    p.add_argument("--profile", default="cpu-ppo-kl-big",
                   help="training profile of the whole-update measurement (default "
                        "cpu-ppo-kl-big, the long-run profile)")
    p.add_argument("--updates", type=_at_least_two, default=3,
                   help="PPO updates timed (>= 2; default 3)")
    p.add_argument("--rollout-steps", type=positive_int, default=None,
                   help="steps per worker per update (default: the profile's)")
    p.add_argument("--overlap", choices=["on", "off", "profile"], default="on",
                   help="collection beside the update: on (default), off, or as the profile says")
    p.add_argument("--init", default="gp3", help="warm start (default: the shipped gp3)")
    add_report_args(p)
    p.set_defaults(func=run)


def _at_least_two(text: str) -> int:
    n = positive_int(text)
    if n < 2:
        raise argparse.ArgumentTypeError(f"--updates {n}: at least 2 (the first cannot overlap)")
    return n


def ppo_throughput(profile: str, updates: int, rollout_steps: int | None, overlap: str,
                   init: str, prediction: str) -> dict:
    """Whole PPO updates through :class:`gp3_ros.training.runner.Trainer` in a temporary run
    directory; the figures of its progress lines."""
    # torch, cv2 (via gp3_ros.policy): loaded on first use, not at import
    from gp3_ros.policy.checkpoint import SHIPPED_POLICIES, policy_path
    from gp3_ros.training.config import load_train_config
    from gp3_ros.training.runner import Trainer

    ppo: dict = {}
    if rollout_steps is not None:
        ppo["rollout_steps"] = rollout_steps
    if overlap != "profile":
        ppo["overlap_collection"] = overlap == "on"
    cfg = load_train_config(profile=profile, overrides={
        "ppo": ppo, "env": {"prediction": prediction}, "run": {"ppo_updates": updates}})
    init_path = policy_path(init) if init in SHIPPED_POLICIES else Path(init)
    with tempfile.TemporaryDirectory(prefix="gp3_bench_train_") as d:
        Trainer(cfg, Path(d) / "run", init_checkpoint=init_path, show_progress=False,
                log=lambda m: None).run()
        recs = [json.loads(x) for x in (Path(d) / "run" / "progress.jsonl").read_text()
                .splitlines()]
    recs = [r for r in recs if r["phase"] == "ppo"]
    steady = recs[1:]
    steps = sum(r["ppo_env_steps"] - p["ppo_env_steps"] for p, r in zip(recs, steady))
    wall = sum(r["wall_s"] - p["wall_s"] for p, r in zip(recs, steady))
    per_update = recs[0]["ppo_env_steps"]
    return {"ppo_steps_per_s": steps / max(wall, 1e-9),
            "ppo_steps_per_s_each": [round(r["ppo_steps_per_s"], 2) for r in recs],
            "collect_only_steps_per_s": recs[0]["collect_steps_per_s"],
            "update_only_steps_per_s": per_update * len(steady) / max(
                sum(r["update_s"] for r in steady), 1e-9),
            "collect_s_each": [round(r["collect_s"], 2) for r in recs],
            "update_s_each": [round(r["update_s"], 2) for r in recs],
            # both at once, each on its own core: the slower one sets the pace
            "overlap_bound_steps_per_s": per_update / max(
                max(np.mean([r["collect_s"] for r in steady]),
                    np.mean([r["update_s"] for r in steady])), 1e-9),
            "update_epochs": [r["epochs"] for r in recs],
            "profile": profile, "updates": updates, "steps_per_update": per_update,
            "overlap_collection": cfg.ppo.overlap_collection,
            "freeze_encoder": cfg.ppo.freeze_encoder, "ppo_n_envs": cfg.env.n_envs}


def _update_rate(policy_cfg, batch: int, repeats: int = 4) -> float:
    # torch, cv2: loaded on first use, not when this module is imported
    import torch

    from gp3_ros.policy.network import GP3NetPolicy

    torch.manual_seed(0)
    m = GP3NetPolicy(policy_cfg, 21, 192, 192)
    opt = torch.optim.Adam(m.parameters(), 3e-5)
    bev = torch.randint(0, 256, (batch, 192, 192, 21), dtype=torch.uint8)
    meas = torch.rand(batch, 5)
    act = torch.rand(batch, 2) * 1.8 - 0.9
    times = []
    for i in range(repeats + 1):  # the first builds oneDNN's kernels
        t0 = time.perf_counter()
        dist, v = m(bev, meas, autocast=True)
        loss = -dist.log_prob(act).mean() + 0.5 * v.pow(2).mean() - 0.01 * dist.entropy().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    return batch / float(np.median(times))


def run(args) -> int:
    # torch, cv2, networkx: loaded on first use, not when this module is imported
    import torch

    from gp3_ros.env.vector_env import make_vector_env
    from gp3_ros.policy import load_policy_config
    from gp3_ros.policy.network import GP3NetPolicy

    pcfg = load_policy_config()
    # --- policy inference, one observation, one core
    torch.set_num_threads(1)
    model = GP3NetPolicy(pcfg, 21, 192, 192).eval()
    bev1 = torch.randint(0, 256, (1, 192, 192, 21), dtype=torch.uint8)
    m1 = torch.zeros(1, 5)
    for _ in range(5):
        model.act(bev1, m1, deterministic=True)
    ts = []
    for _ in range(50):
        t0 = time.perf_counter()
        model.act(bev1, m1, deterministic=True)
        ts.append(time.perf_counter() - t0)
    policy_ms = 1e3 * float(np.median(ts))
    # --- update throughput
    torch.set_num_threads(args.threads)
    upd = _update_rate(pcfg, args.batch)
    upd_fp32 = _update_rate(dataclasses.replace(pcfg, channels_last=False, bf16_autocast=False),
                            args.batch)
    # --- collection
    envs = make_vector_env([args.town], args.n_envs, "regular", 0, None,
                           observation_builder="default", prediction=args.prediction,
                           autoreset_mode="SameStep", bev_layout="hwc")
    try:
        obs, _ = envs.reset(seed=list(range(args.n_envs)))
        for _ in range(10):  # warm-up: predictor weights, oneDNN kernels
            a, _, _ = model.act(torch.from_numpy(obs["bev"]), torch.from_numpy(obs["measurements"]))
            obs, *_ = envs.step(a.numpy())
        t0 = time.perf_counter()
        env_s = 0.0
        for _ in range(args.steps):
            a, _, _ = model.act(torch.from_numpy(obs["bev"]), torch.from_numpy(obs["measurements"]))
            t1 = time.perf_counter()
            obs, *_ = envs.step(a.numpy())
            env_s += time.perf_counter() - t1
        wall = time.perf_counter() - t0
    finally:
        envs.close()
    steps = args.steps * args.n_envs
    figures = {"collect_steps_per_s": steps / wall, "collect_env_wait_fraction": env_s / wall,
               "update_samples_per_s": upd, "update_samples_per_s_fp32_nchw": upd_fp32,
               "update_speedup": upd / upd_fp32, "policy_ms": policy_ms,
               "n_envs": args.n_envs, "prediction": args.prediction, "batch": args.batch,
               "threads": args.threads, "bf16_native": bf16_native()}
    bf16 = "bf16" if bf16_native() else "fp32: no native bf16 on this CPU"
    lines = [f"collection: {figures['collect_steps_per_s']:.0f} env steps/s ({args.n_envs} "
             f"workers, {args.prediction} prediction)",
             f"update: {upd:.0f} samples/s (channels_last + {bf16}), {upd_fp32:.0f} fp32 NCHW "
             f"({figures['update_speedup']:.1f}x)",
             f"policy: {policy_ms:.2f} ms for one observation on one core (target < 5)"]
    if not args.no_ppo:
        figures.update(ppo_throughput(args.profile, args.updates, args.rollout_steps,
                                      args.overlap, args.init, args.prediction))
        lines.append(f"PPO: {figures['ppo_steps_per_s']:.1f} PPO steps/s over whole updates "
                     f"({args.profile}, overlap {figures['overlap_collection']}; collection "
                     f"alone {figures['collect_only_steps_per_s']:.0f}, update alone "
                     f"{figures['update_only_steps_per_s']:.0f} env steps/s)")
    return finish(args, "train", figures, lines)
