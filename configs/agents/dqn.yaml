# DQN hyperparameters (rl-baselines3-zoo style; see ppo.yaml for the layout). DQN acts on one
# Discrete: on hale_env/StarNavJoint-v0 it learns the flat id of (sensor set, manoeuvre),
# 6 x 6 = 36 actions (agents.sb3.FlattenMultiDiscrete). It learns without masks; SB3Policy
# chooses the best allowed Q-value when masks are given.
default:
  policy: MlpPolicy
  learning_rate: 1.0e-4
  buffer_size: 100000   # about 400 episodes
  learning_starts: 2000 # about 8 episodes of random flight first
  batch_size: 64
  train_freq: 4
  gradient_steps: 1
  target_update_interval: 2000
  exploration_fraction: 0.2
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  gamma: 0.99
  max_grad_norm: 10
  normalize: false
  policy_kwargs:
    net_arch: [64, 64]
