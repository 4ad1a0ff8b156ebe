# MaskablePPO (sb3-contrib) hyperparameters, as ppo.yaml: the same defaults, with the
# environment's action_masks() (sensor sets with a sensor in an exclusion zone, climbs and
# descents out of the altitude envelope) removing invalid actions from the distribution.
default:
  policy: MlpPolicy
  n_steps: 512          # per environment
  batch_size: 128
  n_epochs: 10
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: false
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
# The pointing task: its observation mixes unit vectors with log-sigmas and times (scales of
# 1-10), so it is normalised (VecNormalize's running mean and variance, kept in the model file);
# a decision every 10 s, so gamma 0.99 looks some 1000 s ahead, the time a star stays useful.
hale_env/StarTrack-v0:
  normalize: true
  batch_size: 256
  policy_kwargs:
    net_arch: [128, 128]
    activation_fn: tanh
