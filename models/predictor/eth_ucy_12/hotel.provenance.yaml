# Provenance of models/predictor/eth_ucy_12/hotel.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/hotel.pt
sha256: 3774686b5ed402f14bf65872beeb816c66c0ca80769ca74909596a8a350cdb6a
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split hotel at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s); no blend with constant velocity (docs/predictor.md)
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split hotel --horizon 12 --out .cache/train_runs/eth_ucy_12/hotel.pt
  --steps 4500 --seed 0
- cp .cache/train_runs/eth_ucy_12/hotel.pt models/predictor/eth_ucy_12/hotel.pt
data:
  source: eth_ucy
  split: hotel
  trained_on: ../shared/datasets/eth_ucy/hotel/train
  selected_on: hotel/val
  reported_on: hotel/test (the held-out scene)
  n_train_windows: 29676
  n_val_windows: 3000
steps:
  trained: 4500
  selected_step: 500
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.4517
    fde: 1.0011
    mse: 0.6024
  test:
    windows: 1197
    most_likely_ade_fde:
    - 0.3224
    - 0.6138
    best_of_20_ade_fde:
    - 0.2317
    - 0.2721
    kde_nll: -0.444
    constant_velocity_ade_fde:
    - 0.3194
    - 0.6142
    constant_velocity_kde_nll: 2.93
    constant_acceleration_ade_fde:
    - 1.6228
    - 4.1435
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
docs: docs/predictor.md
