# Ours: `cpu-ppo-kl` with 4x the rollout (2048 steps x 4 workers = 8,192 steps an update; Roach
# used 12,288): the anchored fine-tuning drifted into trading a pedestrian stop for speed after
# 25 updates of 2,048 steps, and a pedestrian conflict is rare in a small rollout. The buffer
# holds 8,192 BEVs (about 6.3 GB). Otherwise as `cpu-ppo-kl`.
env:
  n_envs: 4
dagger:
  rounds: 0
ppo:
  rollout_steps: 2048
  epochs: 10
  value_warmup_updates: 1
  bc_coef: 0.1
  entropy_coef: 0.0
  ref_kl_coef: 1.0
  continue_episodes: true
run:
  torch_threads: 1
