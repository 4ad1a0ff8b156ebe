# MaskablePPO with the hyperparameters of each id's Optuna study (rl-zoo3 -optimize),
# written by python -m agents.zoo export-best; the studies are recorded beside the
# models (agents/models/*.study.json). default: maskable-ppo.yaml's.
default:
  policy: MlpPolicy
  n_steps: 512
  batch_size: 128
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize: false
  policy_kwargs:
    net_arch:
    - 64
    - 64
    activation_fn: tanh
hale_env/StarNav-v0:
  policy_kwargs:
    net_arch:
      pi:
      - 64
      - 64
      vf:
      - 64
      - 64
    activation_fn: relu
  clip_range: 0.1
  ent_coef: 1.2343445542868668e-05
  learning_rate: 0.0008604260399188928
  max_grad_norm: 1.00492529798389
  n_epochs: 5
  gamma: 0.9857069279061095
  gae_lambda: 0.9093773652873804
  batch_size: 512
  n_steps: 2048
hale_env/StarNavManoeuvre-v0:
  policy_kwargs:
    net_arch:
      pi:
      - 64
      vf:
      - 64
    activation_fn: tanh
  clip_range: 0.3
  ent_coef: 2.0136314116998745e-07
  learning_rate: 3.575520736687785e-05
  max_grad_norm: 1.615216774023199
  n_epochs: 5
  gamma: 0.9997367383464467
  gae_lambda: 0.9205761930506644
  batch_size: 256
  n_steps: 1024
hale_env/StarNavJoint-v0:
  policy_kwargs:
    net_arch:
      pi:
      - 64
      - 64
      vf:
      - 64
      - 64
    activation_fn: relu
  clip_range: 0.1
  ent_coef: 1.2343445542868668e-05
  learning_rate: 0.0008604260399188928
  max_grad_norm: 1.00492529798389
  n_epochs: 5
  gamma: 0.9857069279061095
  gae_lambda: 0.9093773652873804
  batch_size: 512
  n_steps: 2048
