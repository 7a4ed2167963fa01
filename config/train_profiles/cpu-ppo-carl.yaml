# Ours: `cpu-ppo-heads` with CaRL's reward (Jaeger et al. 2025, arXiv 2504.17838; docs/policy.md,
# "Fine-tuning methods"). CaRL found that PPO stalls on sums of shaped terms like the paper's
# (r_vel + r_pos + r_hd + ...: each term is a local optimum to trade against the others) and
# scales with one term: the route completion gained each step, multiplied down by soft penalties
# (speeding, off the route lanes, off the lane centre), hard infractions ending the episode
# (config/rules.yaml reward.carl_*). Everything else is `cpu-ppo-heads` (frozen encoder, heads-only
# update, decaying KL anchor, overlapped collection) so that a run against the live one compares
# the reward alone; CaRL's own PPO settings (GAE lambda 0.95, clip 0.1, 3 epochs) are left out
# for the same reason. The critic warms up 5 updates instead of 3: the warm start's value head
# learnt the paper's return, not this one. The run `gp3carl_ppo` trains with it (docs/policy.md).
env:
  n_envs: 4
  reward_kind: carl
dagger:
  rounds: 0
ppo:
  rollout_steps: 2048
  epochs: 10
  minibatch_size: 256
  learning_rate: 1.0e-4
  target_kl: 0.02
  value_warmup_updates: 5
  actor_lr_ramp_updates: 10
  bc_coef: 0.0
  entropy_coef: 0.0
  ref_kl_coef: 1.0
  ref_kl_halflife_updates: 40
  freeze_encoder: true
  overlap_collection: true
  continue_episodes: true
run:
  torch_threads: 1
  ppo_updates: 250
