# Ours: one more DAgger round on a warm start, with braking labels raised to 30 % of each
# minibatch (docs/policy.md, "What the imitation needs"). Traced on the default town: every learned model
# coasts (acceleration ~0) at 4.8 m/s onto pedestrians on the crossing after a left turn while the
# expert brakes fully; braking-while-moving is 15 % of the labels, mostly brief. The `cpu-refine`
# profile, with:
# - dagger.braking_fraction 0.3 (moving >= 1 m/s and expert acceleration < -0.2; the standing-still
#   cap of a quarter stays);
# - one round of 12,000 labels with the student driving 90 % (expert 0.1), after a half pass over
#   the earlier labels (--warm-labels) with the new weights, then one pass over all of them.
env:
  n_envs: 4
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 2
dagger:
  rounds: 1
  steps_per_round: 12000
  expert_prob_start: 0.1
  expert_prob_decay: 0.5
  epochs_per_round: 1.0
  warm_epochs: 0.5
  braking_fraction: 0.3
run:
  torch_threads: 1
