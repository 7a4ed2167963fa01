# Provenance of models/predictor/eth_ucy_12/univ.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/univ.pt
sha256: 3015e44d9717395396fe4a36706383d5245c2c52f3c62152e4ce8af1fbc2f9ff
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split univ at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s); no blend with constant velocity (docs/predictor.md)
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split univ --horizon 12 --out .cache/train_runs/eth_ucy_12/univ.pt
  --steps 4500 --seed 0
- cp .cache/train_runs/eth_ucy_12/univ.pt models/predictor/eth_ucy_12/univ.pt
data:
  source: eth_ucy
  split: univ
  trained_on: ../shared/datasets/eth_ucy/univ/train
  selected_on: univ/val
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
  test:
    windows: 24334
    most_likely_ade_fde:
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
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
docs: docs/predictor.md
