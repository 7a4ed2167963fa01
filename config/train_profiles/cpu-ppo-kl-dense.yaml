# Ours: `cpu-ppo-kl` with its rollouts in `dense` traffic (5x the pedestrians and vehicles of
# `regular`). The anchored fine-tuning drifted into trading a pedestrian stop for speed after 25
# updates of 2,048 steps: the imitation model's remaining failures are rare pedestrian and vehicle
# conflicts, and a regular-density rollout seldom holds one. Dense rollouts hold many, so the
# paper's collision terms reach the advantages. The evaluation stays at `regular`. Otherwise as
# `cpu-ppo-kl`: the anchor at weight 1, imitation term 0.1, no entropy bonus, 512 steps x 4
# workers, 10 epochs with the KL stop, one value-only update.
env:
  n_envs: 4
  density: dense
dagger:
  rounds: 0
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 1
  bc_coef: 0.1
  entropy_coef: 0.0
  ref_kl_coef: 1.0
  continue_episodes: true
run:
  torch_threads: 1
