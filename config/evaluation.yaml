# Benchmark suites and driving conditions (gp3_ros/evaluation/config.py, EvaluationConfig).
# Every key is documented in the dataclasses; `gp3 evaluate --config FILE` may give only the keys
# it changes (a `condition_set` there replaces the whole set). Definitions: docs/evaluation.md.

seeds: 5              # evaluation seeds; every figure is the mean (and std) over them (paper: 5)
seed_stride: 100000   # route i of evaluation seed k drives episode seed  --seed + k * stride + i
workers: 2            # worker processes, one SUMO each (this machine has 2 cores)

leaderboard:          # paper Tables 1 and 5: SR / DS per town
  towns: []           # empty: every town of config/towns.yaml
  routes: 20          # routes per town per seed
  density: regular
  condition: nominal

nocrash:              # paper Table 3: training town vs new town x densities x condition groups
  train_town: town01  # NoCrash's Town01
  new_town: town02    # NoCrash's Town02 (a policy evaluated here must not be trained on it)
  densities: [empty, regular, dense]
  routes: 25          # per (town, density, condition group) per seed; route i of seed k drives
                      # the group's condition (k * routes + i) mod 4

conditions:           # paper Table 2: the eight "weathers" in Town 1 and Town 2
  towns: [town01, town02]
  routes: 10          # per (town, condition) per seed
  density: regular

comparison:           # every agent against a reference on the same routes (paired difference and
                      # its standard error; gp3 evaluate --suite comparison --reference AGENT)
  towns: [town01, town02, town03, town04]   # the training towns of the shipped models
  densities: [regular, dense]
  routes: 13          # per (town, density) per seed: 4 x 2 x 13 = 104 routes
  nets:               # maps no model was trained on (${SUMO_HOME}: the installed SUMO)
    - ${SUMO_HOME}/tools/sumolib/scenario/scenarios/RealWorld/RiLSA_example4/rilsa4.net.xml
  net_routes: 20      # per unseen map per seed
  net_density: regular
  seeds: 1            # this suite's seeds (more seeds are more routes: it compares over routes)
  condition: nominal
  reference: imitation  # default --reference when it is among the agents

# The eight conditions. SUMO has no weather: each one shifts what a BEV planner perceives
# (noise, drop-outs, latency on the tracked objects) or how the world behaves (grip, background
# drivers, pedestrians crossing mid-block). group training: a trainer may randomise over it;
# group new: held out. null keeps the world's own value.
condition_set:
  nominal:
    group: training
    description: "the world as in training: exact perception, world.yaml grip"
  noisy_perception:
    group: training
    description: "tracked objects with 0.25 m / 3 deg / 0.3 m/s noise, 5 % drop-outs"
    position_noise_m: 0.25
    yaw_noise_deg: 3.0
    speed_noise_mps: 0.3
    dropout_prob: 0.05
  wet_road:
    group: training
    description: "reduced grip: 2.5 m/s^2 throttle, 5 m/s^2 brake"
    ego_max_accel: 2.5
    ego_max_decel: 5.0
  erratic_drivers:
    group: training
    description: "background drivers: sigma 0.8, 0.3 s reaction, impatience 0.5"
    driver_sigma: 0.8
    driver_action_step_s: 0.3
    driver_impatience: 0.5
  degraded_perception:
    group: new
    description: "tracked objects with 0.6 m / 8 deg / 0.8 m/s noise, 20 % drop-outs"
    position_noise_m: 0.6
    yaw_noise_deg: 8.0
    speed_noise_mps: 0.8
    dropout_prob: 0.20
  perception_latency:
    group: new
    description: "other road users and lights perceived 0.3 s late"
    latency_steps: 3
  icy_road:
    group: new
    description: "low grip: 1.5 m/s^2 throttle, 3 m/s^2 brake; drivers with 1.5 s headway"
    ego_max_accel: 1.5
    ego_max_decel: 3.0
    driver_tau_s: 1.5
  jaywalkers:
    group: new
    description: "a pedestrian crosses mid-block 25-45 m ahead every 12 s; drivers sigma 0.7, 0.5 s reaction"
    jaywalker_interval_s: 12.0
    driver_sigma: 0.7
    driver_action_step_s: 0.5
