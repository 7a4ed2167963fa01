# Ours: a fine-tuning that can move within this machine's budget (docs/policy.md, "Fine-tuning
# methods"). The warm start's state encoder is frozen: collection stores its 256-wide output, not
# the 774 KB observation, and the update trains the policy and value heads only (about 0.1 ms a
# sample against 6-14 for the whole network), so the run is bound by collection and the resume
# state is the heads with their optimizer (2 MB). The critic learns alone first (3 updates,
# PIRLNav's warm-up), then the actor's learning rate ramps up over 10 updates; the anchor to the
# warm start (KL, as `cpu-ppo-kl`) halves every 40 updates instead of holding the policy forever;
# no imitation term (with it the gradient norm was 11-21 against a clip of 0.5: the anchor and
# imitation terms, not the return, drove the update). Collection overlaps the update.
env:
  n_envs: 4
dagger:
  rounds: 0
ppo:
  rollout_steps: 2048
  epochs: 10
  minibatch_size: 256
  learning_rate: 1.0e-4
  target_kl: 0.02
  value_warmup_updates: 3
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
