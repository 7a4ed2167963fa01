# Ours: `cpu-ppo-noent` with the imitation term at full weight (docs/policy.md, "Fine-tuning methods";
# measured: 15 updates from the shipped model gave 0.61 / 0.735, worse than without). Without it held closer, 15 updates of `cpu-ppo-noent` from the shipped model
# made its acceleration density flat in twice as many rollout states (acc_undecided 0.09 -> 0.20)
# and brought the pedestrian collisions back; bc_coef 1.0 weighs -log pi(expert action) on the
# rollout's own states as much as the clipped surrogate.
env:
  n_envs: 4
dagger:
  rounds: 0
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 1
  bc_coef: 1.0
  entropy_coef: 0.0
  continue_episodes: true
run:
  torch_threads: 1
