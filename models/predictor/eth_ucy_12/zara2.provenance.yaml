# Provenance of models/predictor/eth_ucy_12/zara2.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: eth_ucy_12/zara2.pt
sha256: 78b4c59df575713351fca4167b82151754da1bc9e59884592e8d5f6428b9b928
kind: gp3_ros.predictor
class: pedestrian
horizon: 12
summary: pedestrian model of the ETH/UCY leave-one-out split zara2 at the field's protocol, 8 observed -> 12 predicted
  steps of 0.4 s (4.8 s); no blend with constant velocity (docs/predictor.md)
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split zara2 --horizon 12 --out .cache/train_runs/eth_ucy_12/zara2.pt
  --steps 2500 --seed 0
- cp .cache/train_runs/eth_ucy_12/zara2.pt models/predictor/eth_ucy_12/zara2.pt
data:
  source: eth_ucy
  split: zara2
  trained_on: ../shared/datasets/eth_ucy/zara2/train
  selected_on: zara2/val
  reported_on: zara2/test (the held-out scene)
  n_train_windows: 26076
  n_val_windows: 3000
steps:
  trained: 2500
  selected_step: 1500
  seed: 0
  selected_on: val ade
  note: 'launched with --steps 4500, stopped at step 2500 (the machine''s load) and closed with --resume --steps
    2500: batches, learning rate and KL weight depend on the step only, so this is the 2500-step run; the checkpoint''s
    meta total_steps reads 4500'
metrics:
  val:
    ade: 0.497
    fde: 1.0757
    mse: 0.6695
  test:
    windows: 5910
    most_likely_ade_fde:
    - 0.3202
    - 0.7107
    best_of_20_ade_fde:
    - 0.2319
    - 0.3476
    kde_nll: -0.59
    constant_velocity_ade_fde:
    - 0.3239
    - 0.7244
    constant_velocity_kde_nll: 2.942
    constant_acceleration_ade_fde:
    - 0.5947
    - 1.5253
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --horizon 12 --json   (reports/predictor_eth_ucy_12.json)
docs: docs/predictor.md
