# Provenance of models/predictor/eth_ucy/univ.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy/univ.pt
sha256: 89e5982521544e4fadd7b9eee559ba8eb2134e9ddb7601efcb03ff468f9da8b7
kind: gp3_ros.predictor
class: pedestrian
summary: pedestrian model of the ETH/UCY leave-one-out split univ, with the along / across blend with constant velocity
  (cv_blend) fitted on nested leave-one-scene-out folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split univ --out .cache/train_runs/eth_ucy/univ.pt
  --steps 8000 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/nested8k --nested-roots
  .cache/gp3_ros/nested --out .cache/blend --report reports/predictor_nested_axes_eth_ucy.json   (the blend, written
  into a copy of the split model; the 10 nested sub-models: docs/predictor.md; the checkpoint''s meta names the
  earlier research command of the same fit)'
data:
  source: eth_ucy
  split: univ
  trained_on: ../shared/datasets/eth_ucy/univ/train
  selected_on: univ/val
  reported_on: univ/test (the held-out scene)
  n_train_windows: 13140
  n_val_windows: 3000
steps:
  trained: 8000
  selected_step: 2500
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.2466
    fde: 0.5051
    mse: 0.193
  blend_fold_score: 1.9817
  test:
    windows: 28135
    most_likely_ade_fde:
    - 0.2604
    - 0.5493
    constant_velocity_ade_fde:
    - 0.2613
    - 0.5514
    best_of_20_ade_fde:
    - 0.1675
    - 0.2568
    paired_ade_diff_to_cv:
    - -0.0009
    - 0.0002
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --kde-samples 0 --json   (reports/predictor_eth_ucy_blended.json)
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy.json ../shared/datasets/eth_ucy models/predictor/eth_ucy
    --blend per_step_axes_blend   (reports/predictor_nested_axes_paired_se.json)
docs: docs/predictor.md
