# Ours: refining a warm start after the expert's stop rule and the obeyed-stop-sign observation
# (docs/policy.md, "The stop rule"). The `cpu-dagger` profile, with:
# - warm_epochs 1: one pass over the earlier labels (--warm-labels; first-follower labels are
#   converted exactly to the stop rule on load) before round 0, so round 0's student brakes;
# - 3 DAgger rounds of 12,000 labels in the new observation (obeyed stop signs not drawn), the
#   expert driving 30 %, 15 %, 7.5 % of the steps, one pass over all labels after each.
env:
  n_envs: 4
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 2
dagger:
  rounds: 3
  steps_per_round: 12000
  expert_prob_start: 0.3
  expert_prob_decay: 0.5
  epochs_per_round: 1.0
  warm_epochs: 1.0
run:
  torch_threads: 1
