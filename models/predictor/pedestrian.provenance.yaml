# Provenance of models/predictor/pedestrian.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: pedestrian.pt
sha256: 2cceff80b9429446a02021f3205096e73f03085949cc916b0f49033257aee46e
kind: gp3_ros.predictor
class: pedestrian
summary: 'the SUMO runtime pedestrian model: eth_ucy/eth.pt''s weights without its cv_blend (the driving policies
  were trained and evaluated on these predictions)'
command:
- gp3 train-predictor --class pedestrian --eth-ucy ../shared/datasets/eth_ucy --split eth --out .cache/train_runs/eth_ucy/eth.pt
  --steps 8000 --seed 0
- cp .cache/train_runs/eth_ucy/eth.pt models/predictor/pedestrian.pt
data:
  source: eth_ucy
  split: eth
  trained_on: ../shared/datasets/eth_ucy/eth/train (hotel, univ, zara1, zara2)
  selected_on: eth/val
  reported_on: eth/test (biwi_eth)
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
  test_eth:
    windows: 1006
    most_likely_ade_fde:
    - 0.6307
    - 1.2492
    constant_velocity_ade_fde:
    - 0.5924
    - 1.1603
    best_of_20_ade_fde:
    - 0.359
    - 0.529
  commands:
  - gp3 eval-predictor --benchmark eth-ucy --data ../shared/datasets/eth_ucy --models-dir DIR --kde-samples 0 --json   (DIR
    holding this file as eth.pt)
docs: docs/predictor.md
