# Ours: the `cpu-ppo-noent` fine-tuning anchored to its warm start (docs/policy.md, "Fine-tuning
# methods"): ppo.ref_kl_coef 1.0 adds KL(pi || pi_ref) to the loss, pi_ref the policy
# frozen as PPO starts. Without it PPO flattened the sharp imitation densities (the undecided
# share of the rollouts went 0.09 -> 0.20 in 25 updates, and flat means coasting): the target-KL
# stop bounds each update's step, not where the steps add up to. Otherwise as `cpu-ppo-noent`:
# imitation term 0.1, no entropy bonus, episodes continued across updates, lr 3e-5, 512 steps x
# 4 workers, 10 epochs with the KL stop, one value-only update.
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
  ref_kl_coef: 1.0
  continue_episodes: true
run:
  torch_threads: 1
