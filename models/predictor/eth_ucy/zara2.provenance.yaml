# Provenance of models/predictor/eth_ucy/zara2.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy/zara2.pt
sha256: 1bf30a006afd4e8e0ca9c12bba1a7aef8d5dcdeab13f08931d7bc4c66419c166
kind: gp3_ros.predictor
class: pedestrian
summary: pedestrian model of the ETH/UCY leave-one-out split zara2, with the along / across blend with constant
  velocity (cv_blend) fitted on nested leave-one-scene-out folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split zara2 --out .cache/train_runs/eth_ucy/zara2.pt
  --steps 8000 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/nested8k --nested-roots
  .cache/gp3_ros/nested --out .cache/blend --report reports/predictor_nested_axes_eth_ucy.json   (the blend, written
  into a copy of the split model; the 10 nested sub-models: docs/predictor.md; the checkpoint''s meta names the
  earlier research command of the same fit)'
data:
  source: eth_ucy
  split: zara2
  trained_on: ../shared/datasets/eth_ucy/zara2/train
  selected_on: zara2/val
  reported_on: zara2/test (the held-out scene)
  n_train_windows: 31833
  n_val_windows: 3000
steps:
  trained: 8000
  selected_step: 7500
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.2677
    fde: 0.5529
    mse: 0.1982
  blend_fold_score: 1.9894
  test:
    windows: 6881
    most_likely_ade_fde:
    - 0.175
    - 0.3722
    constant_velocity_ade_fde:
    - 0.1761
    - 0.3755
    best_of_20_ade_fde:
    - 0.114
    - 0.1709
    paired_ade_diff_to_cv:
    - -0.0011
    - 0.0002
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --kde-samples 0 --json   (reports/predictor_eth_ucy_blended.json)
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy.json ../shared/datasets/eth_ucy models/predictor/eth_ucy
    --blend per_step_axes_blend   (reports/predictor_nested_axes_paired_se.json)
docs: docs/predictor.md
