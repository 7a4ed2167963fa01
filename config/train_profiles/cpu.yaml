# Ours, for a 2-core CPU (the default of `gp3 train`; docs/policy.md has the measurements):
# - epochs 10: with 30 epochs the update costs ~15x the collection; the target-KL stop (kept at
#   the paper's 0.01) ends most updates before 10 epochs anyway;
# - value_warmup_updates 2: after the DAgger warm start the critic has only seen the mixture
#   policy's returns; two value-only updates keep a random critic from pushing the policy away;
# everything else is the paper's.
ppo:
  epochs: 10
  value_warmup_updates: 2
