# Trajectory predictor: the graph (Trajectron-style) model of GP3Net, its training, evaluation
# and the kinematic baselines. Paper values by default (Table "Trajectory Prediction Module
# Architecture"); where the paper is silent, Trajectron++ values (see docs/predictor.md).
# Loaded by gp3_ros.prediction.graph.load_predictor_config; unknown keys are errors.
# constant-velocity / -acceleration baselines
baseline:
  horizon: 7  # prediction steps of dt (7 x 0.4 s = 2.8 s)
  sigma0: 0.3  # position std at the first predicted step offset (m)
  sigma_growth: 0.6  # growth of the position std per second of horizon (m/s)
# vehicle model
vehicle:
  # network
  model:
    history: 8  # observed steps including now (8 x 0.4 s = 3.2 s)
    horizon: 7  # predicted steps (7 x 0.4 s = 2.8 s)
    dt: 0.4  # spacing of the history and prediction steps (s)
    edge_radius: 45.0  # edge added between two agents closer than this (m)
    edge_addition_filter: [0.25, 0.5, 0.75, 1.0]  # modulating filter: weight of a new edge over its first steps
    edge_removal_filter: [1.0, 0.0]  # modulating filter: weight of a vanished edge over the steps after it left
    neighbour_classes: ["vehicle"]  # agent classes that are neighbours; one edge type per class
    max_neighbours: 32  # neighbours kept per target in training windows (nearest now)
    node_hidden: 32  # node history encoder LSTM size
    edge_hidden: 8  # edge encoder LSTM size
    attention_hidden: 16  # additive attention size over edge types
    future_hidden: 32  # future encoder bi-LSTM size (training only)
    latent_values: 25  # values of the discrete latent z
    pz_hidden: 16  # hidden FC size of p(z|x) and q(z|x,y)
    decoder_hidden: 128  # decoder LSTM size
    gmm_components: 16  # GMM components per step over future velocities
    heading_normalise: true  # rotate each agent's inputs so its heading is +x
    heading_min_speed: 0.5  # below this speed the heading comes from the history displacement, or the world frame is kept (m/s)
    pos_scale: 20.0  # input positions are divided by this (m)
    vel_scale: 10.0  # input/output velocities are divided by this (m/s)
    acc_scale: 5.0  # input accelerations are divided by this (m/s^2)
    log_sigma_min: -4.0  # clamp of the GMM log std of velocity (log m/s)
    log_sigma_max: 3.0  # clamp of the GMM log std of velocity (log m/s)
    component_estimate: "mode"  # trajectory of one z: 'mode' = per step the heaviest GMM component (Trajectron); 'mean' = the GMM mean
    latent_estimate: "expected"  # most likely trajectory: 'most_likely' = that of the most likely z; 'expected' = p(z|x)-weighted average over the inference_modes most likely z (measured more accurate)
    inference_modes: 3  # modes (most likely z values) decoded in inference
    cv_component: false  # GMM component 0 of every step is constant velocity (its velocity residual fixed at 0, weight and spread learned, initially the heaviest): a learned blend with the constant-velocity prior; false = none (checkpoints written before this key)
  # training
  train:
    batch_size: 64  # target agents per step (paper text: 64; its table says 16)
    steps: 20000  # optimiser steps (the CLI's --steps overrides)
    lr: 0.001  # initial learning rate
    lr_decay: 0.9999  # learning rate multiplied by this every step
    lr_min: 1.0e-05  # learning rate floor
    grad_clip: 1.0  # gradient norm clip
    kl_weight_start: 0.0  # KL weight at step 0 (KL annealing)
    kl_weight_end: 1.0  # KL weight after annealing
    kl_anneal_center: 1000  # step of the sigmoid KL-annealing midpoint
    kl_anneal_width: 200.0  # width (steps) of the KL-annealing sigmoid
    kl_free_nats: 0.07  # KL below this (nats) is not penalised
    log_prob_max: 6.0  # per-step log-likelihood clamp against variance collapse
    l2_weight: 1.0  # weight of an auxiliary L2 loss (m, summed over the horizon) on the mixture mean of the decoded z; 0 = the pure ELBO
    gumbel_temperature: 0.5  # Gumbel-softmax temperature of the q(z|x,y) sample
    ema_decay: 0.999  # exponential moving average of the weights (validated and saved); 0 = off
    augment_rotation: true  # rotate each training batch by a random angle
    augment_scale: 1.0  # scale each training window about its target by a log-uniform factor in [1/a, a] (distances and speeds); 1 = off
    augment_mirror: false  # mirror each training window with probability 0.5
    val_every: 500  # validate (and keep the best) every this many steps
    checkpoint_every: 500  # write the resumable checkpoint every this many steps
    val_max_windows: 3000  # validation windows used (a fixed random subset)
    selection_metric: "ade"  # validation metric of the best checkpoint
# pedestrian model
pedestrian:
  # network
  model:
    history: 8  # observed steps including now (8 x 0.4 s = 3.2 s)
    horizon: 7  # predicted steps (7 x 0.4 s = 2.8 s)
    dt: 0.4  # spacing of the history and prediction steps (s)
    edge_radius: 3.0  # edge added between two agents closer than this (m)
    edge_addition_filter: [0.25, 0.5, 0.75, 1.0]  # modulating filter: weight of a new edge over its first steps
    edge_removal_filter: [1.0, 0.0]  # modulating filter: weight of a vanished edge over the steps after it left
    neighbour_classes: ["pedestrian"]  # agent classes that are neighbours; one edge type per class
    max_neighbours: 16  # neighbours kept per target in training windows (nearest now)
    node_hidden: 32  # node history encoder LSTM size
    edge_hidden: 8  # edge encoder LSTM size
    attention_hidden: 16  # additive attention size over edge types
    future_hidden: 32  # future encoder bi-LSTM size (training only)
    latent_values: 25  # values of the discrete latent z
    pz_hidden: 16  # hidden FC size of p(z|x) and q(z|x,y)
    decoder_hidden: 128  # decoder LSTM size
    gmm_components: 16  # GMM components per step over future velocities
    heading_normalise: true  # rotate each agent's inputs so its heading is +x
    heading_min_speed: 0.2  # below this speed the heading comes from the history displacement, or the world frame is kept (m/s)
    pos_scale: 2.0  # input positions are divided by this (m)
    vel_scale: 1.5  # input/output velocities are divided by this (m/s)
    acc_scale: 1.5  # input accelerations are divided by this (m/s^2)
    log_sigma_min: -4.0  # clamp of the GMM log std of velocity (log m/s)
    log_sigma_max: 3.0  # clamp of the GMM log std of velocity (log m/s)
    component_estimate: "mode"  # trajectory of one z: 'mode' = per step the heaviest GMM component (Trajectron); 'mean' = the GMM mean
    latent_estimate: "expected"  # most likely trajectory: 'most_likely' = that of the most likely z; 'expected' = p(z|x)-weighted average over the inference_modes most likely z (measured more accurate)
    inference_modes: 5  # modes (most likely z values) decoded in inference
    cv_component: false  # GMM component 0 of every step is constant velocity (its velocity residual fixed at 0, weight and spread learned, initially the heaviest): a learned blend with the constant-velocity prior; false = none (checkpoints written before this key)
  # training
  train:
    batch_size: 64  # target agents per step (paper text: 64; its table says 16)
    steps: 20000  # optimiser steps (the CLI's --steps overrides)
    lr: 0.001  # initial learning rate
    lr_decay: 0.9999  # learning rate multiplied by this every step
    lr_min: 1.0e-05  # learning rate floor
    grad_clip: 1.0  # gradient norm clip
    kl_weight_start: 0.0  # KL weight at step 0 (KL annealing)
    kl_weight_end: 1.0  # KL weight after annealing
    kl_anneal_center: 1000  # step of the sigmoid KL-annealing midpoint
    kl_anneal_width: 200.0  # width (steps) of the KL-annealing sigmoid
    kl_free_nats: 0.07  # KL below this (nats) is not penalised
    log_prob_max: 6.0  # per-step log-likelihood clamp against variance collapse
    l2_weight: 1.0  # weight of an auxiliary L2 loss (m, summed over the horizon) on the mixture mean of the decoded z; 0 = the pure ELBO
    gumbel_temperature: 0.5  # Gumbel-softmax temperature of the q(z|x,y) sample
    ema_decay: 0.999  # exponential moving average of the weights (validated and saved); 0 = off
    augment_rotation: true  # rotate each training batch by a random angle
    augment_scale: 1.0  # scale each training window about its target by a log-uniform factor in [1/a, a] (distances and speeds); 1 = off
    augment_mirror: false  # mirror each training window with probability 0.5
    val_every: 500  # validate (and keep the best) every this many steps
    checkpoint_every: 500  # write the resumable checkpoint every this many steps
    val_max_windows: 3000  # validation windows used (a fixed random subset)
    selection_metric: "ade"  # validation metric of the best checkpoint
# evaluation
eval:
  samples: 20  # samples for best-of-N minADE/minFDE
  seed: 0  # seed of the sampling
  batch_size: 1024  # windows per evaluation batch
  kde_samples: 2000  # samples per window of the KDE NLL (Trajectron++: 2000); 0 = not computed
# GraphPredictor
inference:
  vehicle_weights: "models/predictor/vehicle.pt"  # vehicle model (relative to the share dir, or absolute)
  pedestrian_weights: "models/predictor/pedestrian.pt"  # pedestrian model (relative to the share dir, or absolute)
  min_history: 2  # agents with fewer valid past points get constant velocity
  decoder_precision: "auto"  # decoder recurrent product: 'fp32'; 'bf16' (bfloat16, AMX / AVX-512 bf16: measured ADE / FDE unchanged, docs/predictor.md); 'auto' = bf16 where the CPU has it
