# Provenance of models/predictor/eth_ucy_12/univ.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/univ.pt
sha256: 963323801aebc10a95102fbe278bd28b67858bd001656a060d8133de0fb61827
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split univ at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s), with the per step axes blend with constant velocity (cv_blend) fitted on nested leave-one-scene-out
  folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split univ --horizon 12 --out .cache/train_runs/eth_ucy_12/univ.pt
  --steps 4500 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/eth_ucy_12/nested4500 --nested-roots
  .cache/train_runs/eth_ucy_12/nested_roots --models-dir .cache/train_runs/eth_ucy_12/shipped_4500 --out .cache/train_runs/eth_ucy_12/blend4500
  --report reports/predictor_nested_axes_eth_ucy_12.json   (the 10 nested sub-models, 4500 steps each at --horizon
  12: docs/predictor.md)'
- cp .cache/train_runs/eth_ucy_12/blend4500/univ.pt models/predictor/eth_ucy_12/univ.pt
data:
  source: eth_ucy
  split: univ
  trained_on: ../shared/datasets/eth_ucy/univ/train
  selected_on: univ/val
  blend_fitted_on: nested folds of univ's train / val files (each training scene held out in turn), never univ/test
  reported_on: univ/test (the held-out scene)
  n_train_windows: 9874
  n_val_windows: 2800
steps:
  trained: 4500
  selected_step: 4500
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.3805
    fde: 0.8285
    mse: 0.5226
  blend_kind: per_step_axes_blend
  blend_fold_score: 1.9611
  test:
    windows: 24334
    most_likely_ade_fde:
    - 0.5241
    - 1.1644
    model_alone_ade_fde:
    - 0.5713
    - 1.2641
    best_of_20_ade_fde:
    - 0.3295
    - 0.5586
    kde_nll: 0.679
    constant_velocity_ade_fde:
    - 0.5242
    - 1.1651
    constant_velocity_kde_nll: 2.964
    constant_acceleration_ade_fde:
    - 0.989
    - 2.5144
    paired_ade_diff_to_cv:
    - -0.0001
    - 0.0006
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
  - gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/eth_ucy_12/nested4500 --nested-roots
    .cache/train_runs/eth_ucy_12/nested_roots --models-dir .cache/train_runs/eth_ucy_12/shipped_4500 --out .cache/train_runs/eth_ucy_12/blend4500
    --report reports/predictor_nested_axes_eth_ucy_12.json
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy_12.json ../shared/datasets/eth_ucy .cache/train_runs/eth_ucy_12/shipped_4500
    --blend per_step_axes_blend   (reports/predictor_nested_axes_eth_ucy_12_paired_se.json)
docs: docs/predictor.md
