# The GP3Net policy network (gp3_ros/policy). Loaded by gp3_ros.policy.load_policy_config;
# unknown keys are errors. Sizes are the paper's "State Encoder" and "Policy Network" tables.
conv_channels: [8, 16, 32, 64, 128, 256]  # output channels of the 6 BEV convs (paper)
conv_kernels: [5, 5, 5, 3, 3, 3]  # kernel sizes (paper)
conv_strides: [2, 2, 2, 2, 2, 1]  # strides (not in the paper: Roach's)
measurement_hidden: [256, 256]  # the O_m MLP (paper)
state_hidden: 512  # FC after the concatenation (paper)
state_dim: 256  # the state (paper)
policy_hidden: 256  # policy head FC (paper)
value_hidden: 256  # value head FC (not in the paper)
value_scale: 50.0  # the value head predicts returns / this (keeps the value gradient at the policy's scale)
min_concentration: 1.0  # alpha, beta = softplus(x) + this (1: unimodal Betas, as Roach)
max_concentration: 500.0  # numerical guard for the imitation likelihood
previous_action_input: false  # feed the previous action (O_m throttle, brake, steer) to the network (paper: yes; off: imitation copies it, docs/deviations.md)
speed_scale: 10.0  # vx, vy divided by this before the O_m MLP (m/s)
channels_last: true  # CNN memory format (3x faster on this CPU)
bf16_autocast: true  # bf16 CNN in training updates, where the CPU runs bf16 natively (AMX / AVX-512 bf16; elsewhere fp32)
