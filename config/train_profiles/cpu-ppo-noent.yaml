# Ours: the `cpu-ppo` fine-tuning without the entropy bonus (docs/policy.md, "Fine-tuning
# methods"). The Beta's entropy on [0, 1] with alpha, beta >= 1 is largest at alpha = beta = 1,
# the flat density whose deterministic action is 0 (coasting); the imitation policies are already
# flat in 20-39 % of the labelled states, and the traced pedestrian collision happened in exactly
# that state, so the paper's bonus (0.01) pushes the deterministic policy towards the failure.
# Otherwise as `cpu-ppo`: imitation term 0.1, episodes continued across updates, lr 3e-5,
# 512 steps x 4 workers, 10 epochs with the KL stop, one value-only update.
env:
  n_envs: 4
dagger:
  rounds: 0
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 1
  bc_coef: 0.1
  entropy_coef: 0.0
  continue_episodes: true
run:
  torch_threads: 1
