# Provenance of models/predictor/eth_ucy_12/eth.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/eth.pt
sha256: d03465be033fad3ecd72409a69f28be9d067aba3093e14415fb6e942700537f3
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split eth at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s), with the per step axes blend with constant velocity (cv_blend) fitted on nested leave-one-scene-out
  folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split eth --horizon 12 --out .cache/train_runs/eth_ucy_12/eth.pt
  --steps 4500 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/eth_ucy_12/nested4500 --nested-roots
  .cache/train_runs/eth_ucy_12/nested_roots --models-dir .cache/train_runs/eth_ucy_12/shipped_4500 --out .cache/train_runs/eth_ucy_12/blend4500
  --report reports/predictor_nested_axes_eth_ucy_12.json   (the 10 nested sub-models, 4500 steps each at --horizon
  12: docs/predictor.md)'
- cp .cache/train_runs/eth_ucy_12/blend4500/eth.pt models/predictor/eth_ucy_12/eth.pt
data:
  source: eth_ucy
  split: eth
  trained_on: ../shared/datasets/eth_ucy/eth/train
  selected_on: eth/val
  blend_fitted_on: nested folds of eth's train / val files (each training scene held out in turn), never eth/test
  reported_on: eth/test (the held-out scene)
  n_train_windows: 30307
  n_val_windows: 3000
steps:
  trained: 4500
  selected_step: 4000
  seed: 0
  selected_on: val ade
  note: 'launched with --steps 8000, stopped at step 4500 (the machine''s load) and closed with --resume --steps
    4500: batches, learning rate and KL weight depend on the step only, so this is the 4500-step run; the checkpoint''s
    meta total_steps reads 8000'
metrics:
  val:
    ade: 0.4367
    fde: 0.9584
    mse: 0.5482
  blend_kind: per_step_axes_blend
  blend_fold_score: 1.9696
  test:
    windows: 364
    most_likely_ade_fde:
    - 1.0555
    - 2.2093
    model_alone_ade_fde:
    - 1.0224
    - 2.0787
    best_of_20_ade_fde:
    - 0.696
    - 1.2213
    kde_nll: 4.113
    constant_velocity_ade_fde:
    - 1.0755
    - 2.2819
    constant_velocity_kde_nll: 3.139
    constant_acceleration_ade_fde:
    - 3.7122
    - 9.4411
    paired_ade_diff_to_cv:
    - -0.0199
    - 0.0053
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
  - gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/eth_ucy_12/nested4500 --nested-roots
    .cache/train_runs/eth_ucy_12/nested_roots --models-dir .cache/train_runs/eth_ucy_12/shipped_4500 --out .cache/train_runs/eth_ucy_12/blend4500
    --report reports/predictor_nested_axes_eth_ucy_12.json
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy_12.json ../shared/datasets/eth_ucy .cache/train_runs/eth_ucy_12/shipped_4500
    --blend per_step_axes_blend   (reports/predictor_nested_axes_eth_ucy_12_paired_se.json)
docs: docs/predictor.md
