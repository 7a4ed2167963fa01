# The paper's PPO settings (Table "Policy Network Architecture and Hyperparameter Details"):
# they are the defaults of config/train.yaml, so this profile changes nothing and exists to name
# them. clip 0.2, 30 epochs, gamma 0.99, target KL 0.01, GAE lambda 0.97, lr 3e-5.
ppo:
  epochs: 30
  learning_rate: 3.0e-5
  clip_ratio: 0.2
  gamma: 0.99
  target_kl: 0.01
  gae_lambda: 0.97
