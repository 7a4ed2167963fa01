# Ours: continue a DAgger warm start (the `cpu` profile's settings, plus): start from an earlier
# run's model (--init) and labels (--warm-labels), with the expert driving rarely (0.1, 0.05) and
# 2 passes over all labels per round. It exists because the session's first run (4 rounds, one
# pass per round: 940 gradient steps) was undertrained (docs/policy.md, results).
env:
  n_envs: 4
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 2
dagger:
  rounds: 2
  steps_per_round: 10000
  expert_prob_start: 0.1
  expert_prob_decay: 0.5
  epochs_per_round: 2.0
run:
  torch_threads: 1
