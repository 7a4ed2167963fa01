"""``gp3 bench train``: what a training run costs on this machine.

- ``collect_steps_per_s``: environment steps per second while collecting as the trainer does
  (vector env of ``--n-envs`` workers, full 21-channel observation with the learned predictor at
  its cadence, the policy sampling actions in the learner process);
- ``update_samples_per_s``: samples per second through one PPO minibatch update (forward,
  backward, Adam) with the shipped settings (channels_last + bf16 autocast), next to the same in
  fp32 / default layout (``update_samples_per_s_fp32_nchw``) to show the lever on this CPU;
- ``policy_ms``: one observation through the policy (deterministic action) on one core.
Reports, never asserts. Other processes sharing the cores change every figure: compare figures of
one run with each other.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from gp3_ros.cli.common import positive_int
from gp3_ros.core.cpu import bf16_native


def register(sub) -> None:
    from gp3_ros.benchmarks.report import add_report_args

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
    add_report_args(p)
    p.set_defaults(func=run)


def _update_rate(policy_cfg, batch: int, repeats: int = 4) -> float:
    import torch

    from gp3_ros.policy.network import GP3NetPolicy

    torch.manual_seed(0)
    m = GP3NetPolicy(policy_cfg, 21, 192, 192)
    opt = torch.optim.Adam(m.parameters(), 3e-5)
    bev = torch.randint(0, 256, (batch, 21, 192, 192), dtype=torch.uint8)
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
    import torch

    from gp3_ros.benchmarks.report import finish
    from gp3_ros.env.vector_env import make_vector_env
    from gp3_ros.policy import load_policy_config
    from gp3_ros.policy.network import GP3NetPolicy

    pcfg = load_policy_config()
    # --- policy inference, one observation, one core
    torch.set_num_threads(1)
    model = GP3NetPolicy(pcfg, 21, 192, 192).eval()
    bev1 = torch.randint(0, 256, (1, 21, 192, 192), dtype=torch.uint8)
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
                           autoreset_mode="SameStep")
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
    return finish(args, "train", figures, lines)
