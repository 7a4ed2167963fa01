# Provenance of models/predictor/eth_ucy/eth.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy/eth.pt
sha256: 1ef5760e25673dbd5069d6794f335a2711bb71ee17df12d9a0a2e60069e18d80
kind: gp3_ros.predictor
class: pedestrian
summary: pedestrian model of the ETH/UCY leave-one-out split eth, with the along / across blend with constant velocity
  (cv_blend) fitted on nested leave-one-scene-out folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split eth --out .cache/train_runs/eth_ucy/eth.pt
  --steps 8000 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/nested8k --nested-roots
  .cache/gp3_ros/nested --out .cache/blend --report reports/predictor_nested_axes_eth_ucy.json   (the blend, written
  into a copy of the split model; the 10 nested sub-models: docs/predictor.md; the checkpoint''s meta names the
  earlier research command of the same fit)'
data:
  source: eth_ucy
  split: eth
  trained_on: ../shared/datasets/eth_ucy/eth/train
  selected_on: eth/val
  reported_on: eth/test (the held-out scene)
  n_train_windows: 36478
  n_val_windows: 3000
steps:
  trained: 8000
  selected_step: 8000
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.2341
    fde: 0.4913
    mse: 0.1617
  blend_fold_score: 1.9907
  test:
    windows: 1006
    most_likely_ade_fde:
    - 0.5817
    - 1.1319
    constant_velocity_ade_fde:
    - 0.5924
    - 1.1603
    best_of_20_ade_fde:
    - 0.3592
    - 0.5294
    paired_ade_diff_to_cv:
    - -0.0106
    - 0.003
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --kde-samples 0 --json   (reports/predictor_eth_ucy_blended.json)
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy.json ../shared/datasets/eth_ucy models/predictor/eth_ucy
    --blend per_step_axes_blend   (reports/predictor_nested_axes_paired_se.json)
docs: docs/predictor.md
