# Ours, for a 2-core CPU (the default of `gp3 train`; docs/policy.md has the measurements):
# - 4 workers over the four urban/mixed towns (so every town is in the batch), 512 steps each:
#   2048 samples an update, 1.6 GB of uint8 observations;
# - epochs 10: with 30 epochs the update costs ~15x the collection; the target-KL stop (kept at
#   the paper's 0.01) ends most updates before 10 epochs anyway;
# - value_warmup_updates 2: after the DAgger warm start the critic has only seen the mixture
#   policy's returns; two value-only updates keep it from pushing the warm-started policy away;
# - DAgger 4 rounds x 12,000 labels, one pass over all labels per round (48,000 labels, about
#   0.6 GB compressed);
# - one learner thread: on these 2 shared cores a 2-thread oneDNN update is 3-6x slower than one
#   thread as soon as anything else runs (measured, docs/policy.md).
# Everything else is the paper's.
env:
  n_envs: 4
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 2
dagger:
  rounds: 4
  steps_per_round: 12000
  epochs_per_round: 1.0
run:
  torch_threads: 1
