# Provenance of models/predictor/eth_ucy_12/zara1.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/zara1.pt
sha256: 48b752ef6b54c2dffae8f49efd9400a652d2e75f2c018aac0ffd5e00c3eb5ee3
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split zara1 at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s); no blend with constant velocity (docs/predictor.md)
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split zara1 --horizon 12 --out .cache/train_runs/eth_ucy_12/zara1.pt
  --steps 4500 --seed 0
- cp .cache/train_runs/eth_ucy_12/zara1.pt models/predictor/eth_ucy_12/zara1.pt
data:
  source: eth_ucy
  split: zara1
  trained_on: ../shared/datasets/eth_ucy/zara1/train
  selected_on: zara1/val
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
  test:
    windows: 2356
    most_likely_ade_fde:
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
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
docs: docs/predictor.md
