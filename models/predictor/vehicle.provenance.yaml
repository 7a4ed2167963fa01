# Provenance of models/predictor/vehicle.pt: what made it, on what data, how far it trained, what it measures.
# The sha256 is checked by test/test_model_provenance.py.
file: vehicle.pt
sha256: e6ede147e0ce74e180ba1cfb60b0001ea50f915f2b9baa481abb64e1650d1825
kind: gp3_ros.predictor
class: vehicle
summary: vehicle model trained on SUMO traffic of 19 maps (generated grids, spiders, random nets, a motorway ramp,
  a highway, a corridor, five RiLSA junctions, towns 01/03/04/06)
command:
- 'gp3 collect ... --out .cache/collect/varied   (the training and validation maps: docs/predictor.md, ''Shipped
  weights'')'
- gp3 train-predictor --class vehicle --data .cache/collect/varied --out .cache/train_runs/vehicle_v2/vehicle.pt
  --steps 16000 --seed 0
data:
  source: gp3_collect
  data_dir_in_meta: /work/main/.cache/collect/mix
  note: the meta's data directory is the training collection with the validation maps linked in as val/ (docs/predictor.md)
  trained_on: 31 SUMO units on 19 maps
  selected_on: spider5, rand13, rilsa4, game cross (val/)
  reported_on: held-out town02 and held-out real maps (A10 motorway, RiLSA example 2, issue 11's networks)
  n_train_windows: 30763
  n_val_windows: 3000
steps:
  trained: 16000
  selected_step: 16000
  seed: 0
  selected_on: val ade
metrics:
  val:
    ade: 0.7144
    fde: 1.7704
    mse: 4.2844
  test_town02:
    windows: 11405
    most_likely_ade_fde:
    - 0.66
    - 1.628
    constant_velocity_ade_fde:
    - 1.156
    - 2.599
    constant_acceleration_ade_fde:
    - 0.846
    - 2.19
  test_real_maps:
    windows: 26209
    most_likely_ade_fde:
    - 0.383
    - 0.931
    constant_velocity_ade_fde:
    - 0.597
    - 1.342
    constant_acceleration_ade_fde:
    - 0.459
    - 1.162
  commands:
  - gp3 eval-predictor --model vehicle --data .cache/collect/town02 --json
  - gp3 eval-predictor --model vehicle --data .cache/collect/{realtest_a10,realtest_rilsa2,realtest_issue11} --json
docs: docs/predictor.md
