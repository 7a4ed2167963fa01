# Provenance of models/predictor/eth_ucy/zara1.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy/zara1.pt
sha256: 01ac4dcd404e73b7713de5a40f8fe641c181b397ba380b8e6ed9ba800efbbe51
kind: gp3_ros.predictor
class: pedestrian
summary: pedestrian model of the ETH/UCY leave-one-out split zara1, with the along / across blend with constant
  velocity (cv_blend) fitted on nested leave-one-scene-out folds of its training scenes
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split zara1 --out .cache/train_runs/eth_ucy/zara1.pt
  --steps 8000 --seed 0
- 'gp3 fit-blend --eth-ucy ../shared/datasets/eth_ucy --nested-models .cache/train_runs/nested8k --nested-roots
  .cache/gp3_ros/nested --out .cache/blend --report reports/predictor_nested_axes_eth_ucy.json   (the blend, written
  into a copy of the split model; the 10 nested sub-models: docs/predictor.md; the checkpoint''s meta names the
  earlier research command of the same fit)'
data:
  source: eth_ucy
  split: zara1
  trained_on: ../shared/datasets/eth_ucy/zara1/train
  selected_on: zara1/val
  reported_on: zara1/test (the held-out scene)
  n_train_windows: 34521
  n_val_windows: 3000
steps:
  trained: 8000
  selected_step: 1500
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.2514
    fde: 0.5182
    mse: 0.1885
  blend_fold_score: 1.9935
  test:
    windows: 3085
    most_likely_ade_fde:
    - 0.211
    - 0.4444
    constant_velocity_ade_fde:
    - 0.2121
    - 0.4476
    best_of_20_ade_fde:
    - 0.1532
    - 0.202
    paired_ade_diff_to_cv:
    - -0.0011
    - 0.0005
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --kde-samples 0 --json   (reports/predictor_eth_ucy_blended.json)
  - python -m studies.blend_paired_se reports/predictor_nested_axes_eth_ucy.json ../shared/datasets/eth_ucy models/predictor/eth_ucy
    --blend per_step_axes_blend   (reports/predictor_nested_axes_paired_se.json)
docs: docs/predictor.md
