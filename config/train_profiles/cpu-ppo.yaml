# Ours: PPO fine-tuning of a warm-started policy (`--init RUN/imitation.pt`), no DAgger rounds
# (docs/policy.md, "Fine-tuning methods"). The `cpu` profile, plus:
# - ppo.bc_coef 0.1: -log pi(expert action) on the rollout's own states joins the PPO loss.
#   At the imitation optimum its gradient averages to zero, so it acts only when PPO pulls the
#   policy away from the expert (the first fine-tuning, without it, lost 0.1 DS on the training
#   towns while it gained elsewhere);
# - ppo.continue_episodes true: episodes run on across updates (with 512 steps a worker, a
#   restart each update showed PPO only the first 51 s of every route);
# - the paper's learning rate (3e-5): 1e-4 moved the sharp imitation policy by an approximate KL
#   of 0.97 in its first epoch (the stop is at 0.01);
# - 512 steps x 4 workers per update, 10 epochs (the KL stop ends most updates earlier), one
#   value-only update while the critic adapts to the stochastic policy.
env:
  n_envs: 4
dagger:
  rounds: 0
ppo:
  rollout_steps: 512
  epochs: 10
  value_warmup_updates: 1
  bc_coef: 0.1
  continue_episodes: true
run:
  torch_threads: 1
