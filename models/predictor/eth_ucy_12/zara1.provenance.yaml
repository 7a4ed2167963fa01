# Provenance of models/predictor/eth_ucy_12/zara1.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/zara1.pt
sha256: b44ba129f0f4b25b39ce51f5f00b7e142b342cea863172d782573fb0133ca1a4
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split zara1 at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s), with the per step axes blend with constant velocity (cv_blend) fitted on nested leave-one-scene-out
  folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split zara1 --horizon 12 --out .cache/train_runs/eth_ucy_12/zara1.pt
  --steps 4500 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/eth_ucy_12/nested4500 --nested-roots
  .cache/train_runs/eth_ucy_12/nested_roots --models-dir .cache/train_runs/eth_ucy_12/shipped_4500 --out .cache/train_runs/eth_ucy_12/blend4500
  --report reports/predictor_nested_axes_eth_ucy_12.json   (the 10 nested sub-models, 4500 steps each at --horizon
  12: docs/predictor.md)'
- cp .cache/train_runs/eth_ucy_12/blend4500/zara1.pt models/predictor/eth_ucy_12/zara1.pt
data:
  source: eth_ucy
  split: zara1
  trained_on: ../shared/datasets/eth_ucy/zara1/train
  selected_on: zara1/val
  blend_fitted_on: nested folds of zara1's train / val files (each training scene held out in turn), never zara1/test
  reported_on: zara1/test (the held-out scene)
  n_train_windows: 28577
  n_val_windows: 3000
steps:
  trained: 4500
  selected_step: 2000
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.4444
    fde: 0.9683
    mse: 0.6023
  blend_kind: per_step_axes_blend
  blend_fold_score: 1.9684
  test:
    windows: 2356
    most_likely_ade_fde:
    - 0.4259
    - 0.9474
    model_alone_ade_fde:
    - 0.4323
    - 0.97
    best_of_20_ade_fde:
    - 0.2843
    - 0.4243
    kde_nll: 0.179
    constant_velocity_ade_fde:
    - 0.4272
    - 0.9524
    constant_velocity_kde_nll: 2.944
    constant_acceleration_ade_fde:
    - 0.8282
    - 2.0922
    paired_ade_diff_to_cv:
    - -0.0013
    - 0.0007
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
  - gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/eth_ucy_12/nested4500 --nested-roots
    .cache/train_runs/eth_ucy_12/nested_roots --models-dir .cache/train_runs/eth_ucy_12/shipped_4500 --out .cache/train_runs/eth_ucy_12/blend4500
    --report reports/predictor_nested_axes_eth_ucy_12.json
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy_12.json ../shared/datasets/eth_ucy .cache/train_runs/eth_ucy_12/shipped_4500
    --blend per_step_axes_blend   (reports/predictor_nested_axes_eth_ucy_12_paired_se.json)
docs: docs/predictor.md
