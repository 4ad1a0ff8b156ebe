# PPO hyperparameters (rl-baselines3-zoo style): a `default` section, and optionally one section
# per environment id whose keys replace the default's. Keys are PPO's constructor arguments, and
# `normalize` (VecNormalize: true or {norm_obs: .., norm_reward: ..}); the number of environments
# and timesteps come from `hale-env train`, not from here.
#
# An episode is 240 steps of 60 s (4 h) and the reward is minus the mean horizontal error in km
# (about -0.1 to -3 per step): gamma 0.99 looks about 100 steps (1.7 h) ahead, the time over
# which an INS left without stars drifts kilometres. 512 steps per environment (about two
# episodes each) make every update see whole day-cruise episodes.
default:
  policy: MlpPolicy
  n_steps: 512          # per environment: 1024 transitions per update with 2 environments
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01        # the sensor choice is a six-way categorical: keep it from collapsing early
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: false      # the observation is already of order one (see the environment's table)
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
