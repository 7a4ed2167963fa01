# Provenance of models/predictor/eth_ucy/hotel.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy/hotel.pt
sha256: 63357f04fdf41ebc014d6b20736b829370730acd02d3ae65d9303d5aafe7477e
kind: gp3_ros.predictor
class: pedestrian
summary: pedestrian model of the ETH/UCY leave-one-out split hotel, with the along / across blend with constant
  velocity (cv_blend) fitted on nested leave-one-scene-out folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split hotel --out .cache/train_runs/eth_ucy/hotel.pt
  --steps 8000 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/nested8k --nested-roots
  .cache/gp3_ros/nested --out .cache/blend --report reports/predictor_nested_axes_eth_ucy.json   (the blend, written
  into a copy of the split model; the 10 nested sub-models: docs/predictor.md; the checkpoint''s meta names the
  earlier research command of the same fit)'
data:
  source: eth_ucy
  split: hotel
  trained_on: ../shared/datasets/eth_ucy/hotel/train
  selected_on: hotel/val
  reported_on: hotel/test (the held-out scene)
  n_train_windows: 35588
  n_val_windows: 3000
steps:
  trained: 8000
  selected_step: 4500
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.2526
    fde: 0.5307
    mse: 0.1895
  blend_fold_score: 1.9766
  test:
    windows: 2083
    most_likely_ade_fde:
    - 0.2353
    - 0.4229
    constant_velocity_ade_fde:
    - 0.2281
    - 0.413
    best_of_20_ade_fde:
    - 0.1478
    - 0.1811
    paired_ade_diff_to_cv:
    - 0.0071
    - 0.001
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --kde-samples 0 --json   (reports/predictor_eth_ucy_blended.json)
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy.json ../shared/datasets/eth_ucy models/predictor/eth_ucy
    --blend per_step_axes_blend   (reports/predictor_nested_axes_paired_se.json)
docs: docs/predictor.md
