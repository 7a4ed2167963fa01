# Provenance of models/predictor/eth_ucy_12/eth.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/eth.pt
sha256: 58a041673a577cc7e3de3c497f8e5b13fa9f5938fec04574af2683d2ca01873a
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split eth at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s); no blend with constant velocity (docs/predictor.md)
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split eth --horizon 12 --out .cache/train_runs/eth_ucy_12/eth.pt
  --steps 4500 --seed 0
- cp .cache/train_runs/eth_ucy_12/eth.pt models/predictor/eth_ucy_12/eth.pt
data:
  source: eth_ucy
  split: eth
  trained_on: ../shared/datasets/eth_ucy/eth/train
  selected_on: eth/val
  reported_on: eth/test (the held-out scene)
  n_train_windows: 30307
  n_val_windows: 3000
steps:
  trained: 4500
  selected_step: 4000
  seed: 0
  selected_on: val ade
  note: 'launched with --steps 8000, stopped at step 4500 (the machine''s load) and closed with --resume --steps
    4500: batches, learning rate and KL weight depend on the step only, so this is the 4500-step run; the checkpoint''s
    meta total_steps reads 8000'
metrics:
  val:
    ade: 0.4367
    fde: 0.9584
    mse: 0.5482
  test:
    windows: 364
    most_likely_ade_fde:
    - 1.0224
    - 2.0787
    best_of_20_ade_fde:
    - 0.696
    - 1.2213
    kde_nll: 4.113
    constant_velocity_ade_fde:
    - 1.0755
    - 2.2819
    constant_velocity_kde_nll: 3.139
    constant_acceleration_ade_fde:
    - 3.7122
    - 9.4411
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
docs: docs/predictor.md
