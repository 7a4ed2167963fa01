"""``gp3 train``: train the GP3Net policy: DAgger warm start from the privileged expert, then PPO.

One run directory holds everything (state.pt to resume, imitation.pt, policy.pt, progress.jsonl,
TensorBoard in tb/); see gp3_ros.training.runner. Settings: config/train.yaml (the paper's PPO
values) with ``--profile cpu`` (ours, the default: docs/policy.md says why) or ``--profile paper``.
Ablations with the same trainer: ``--prediction none`` (no O_f) and ``--prediction cv``
(constant-velocity O_f). Ctrl-C / SIGTERM keep the last finished round/update; ``--resume``
continues the run exactly.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gp3_ros.cli.common import (add_json_flag, emit_json, log, non_negative_int, positive_int,
                                seed_int)


def register(sub) -> None:
    p = sub.add_parser("train", help="train the GP3Net policy (DAgger warm start + PPO)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--run-dir", type=Path, required=True, help="run directory (created)")
    p.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    p.add_argument("--config", type=Path, default=None, help="train.yaml (default: shipped)")
    p.add_argument("--profile", default="cpu", help="settings profile laid over the config "
                   "(config/train_profiles/NAME.yaml: cpu, the default, and cpu-continue, "
                   "cpu-dagger, cpu-refine, cpu-ppo are ours; paper is the paper's PPO)")
    p.add_argument("--policy-config", type=Path, default=None,
                   help="policy.yaml (network sizes; default: shipped)")
    p.add_argument("--prediction", choices=["graph", "cv", "none"], default=None,
                   help="O_f: graph (GP3Net, default), cv (ablation), none (ablation)")
    p.add_argument("--towns", nargs="+", default=None, help="training towns")
    p.add_argument("--n-envs", type=positive_int, default=None, help="worker processes")
    p.add_argument("--density", default=None, help="empty, regular or dense")
    p.add_argument("--dagger-rounds", type=non_negative_int, default=None, help="DAgger rounds (0 = PPO "
                   "from scratch, as the paper)")
    p.add_argument("--dagger-steps", type=positive_int, default=None, help="labels per DAgger round")
    p.add_argument("--ppo-updates", type=non_negative_int, default=None, help="PPO updates in total")
    p.add_argument("--rollout-steps", type=positive_int, default=None, help="steps per worker per update")
    p.add_argument("--init", type=Path, default=None,
                   help="initial weights from this policy checkpoint (with --dagger-rounds 0: "
                        "PPO starts from it)")
    p.add_argument("--warm-labels", type=Path, default=None,
                   help="an earlier run's labels/ folder: its DAgger labels join the data "
                        "before round 0 (continuing a warm start)")
    p.add_argument("--seed", type=seed_int, default=None, help="run seed")
    p.add_argument("--device", default="cpu", help="cpu or cuda (when a GPU exists)")
    p.add_argument("--threads", type=positive_int, default=None, help="torch threads of the learner")
    p.add_argument("--backend", choices=["local", "ray"], default="local",
                   help="rollout workers: local processes (default) or Ray actors")
    p.add_argument("--ray-address", default=None,
                   help="with --backend ray: address of an existing Ray cluster (default: start "
                        "a local Ray instance)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    # heavy imports stay inside run: `gp3 --help` imports every subcommand module
    from gp3_ros.policy.config import load_policy_config
    from gp3_ros.training.config import load_train_config
    from gp3_ros.training.runner import Trainer

    over: dict = {"env": {}, "ppo": {}, "dagger": {}, "run": {}}
    for key, section, name in (("prediction", "env", "prediction"), ("towns", "env", "towns"),
                               ("n_envs", "env", "n_envs"), ("density", "env", "density"),
                               ("dagger_rounds", "dagger", "rounds"),
                               ("dagger_steps", "dagger", "steps_per_round"),
                               ("ppo_updates", "run", "ppo_updates"),
                               ("rollout_steps", "ppo", "rollout_steps"),
                               ("seed", "run", "seed"), ("threads", "run", "torch_threads")):
        v = getattr(args, key)
        if v is not None:
            over[section][name] = v
    if args.towns:
        from gp3_ros.world.towns import resolve_town

        for t in args.towns:
            resolve_town(t, None)  # a bad name fails here, in one line
    cfg = load_train_config(args.config, args.profile, over)
    trainer = Trainer(cfg, args.run_dir, load_policy_config(args.policy_config),
                      device=args.device, resume=args.resume, init_checkpoint=args.init,
                      warm_labels=args.warm_labels,
                      backend=args.backend, ray_address=args.ray_address, log=log,
                      show_progress=not args.quiet and sys.stderr.isatty())
    result = trainer.run()
    log(f"train: {result['env_steps']} env steps, {result['dagger_rounds_done']} DAgger rounds, "
        f"{result['ppo_updates_done']} PPO updates, {result['wall_s']:.0f} s; {args.run_dir}")
    if args.json:
        emit_json(result)
    return 0
