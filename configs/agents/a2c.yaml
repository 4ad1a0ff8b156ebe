# A2C hyperparameters (rl-baselines3-zoo style; see ppo.yaml for the layout). Short rollouts,
# one gradient step each: 32 steps per environment (half an hour of flight) between updates.
default:
  policy: MlpPolicy
  n_steps: 32           # per environment
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  use_rms_prop: true
  normalize_advantage: false
  normalize: false
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
