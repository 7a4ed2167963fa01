# Ours: the second warm start (docs/policy.md, "What the imitation needs"). The `cpu` profile, plus:
# - warm_epochs 3: three passes over an earlier run's labels (--warm-labels) before round 0, so
#   the student that drives round 0 already drives;
# - the expert drives 30 % of round 0's steps, then 15 %, 7.5 % (DAgger: the student's own states
#   get labelled);
# - standing-still states capped at a quarter of each minibatch (dagger.stopped_fraction, default);
# - the policy does not see its previous action (policy.previous_action_input: false, default).
# The first run (4 rounds, one pass each: 940 gradient steps, action MAE 0.37) was undertrained
# and, seeing its previous action, learned to repeat it.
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
  warm_epochs: 3.0
run:
  torch_threads: 1
