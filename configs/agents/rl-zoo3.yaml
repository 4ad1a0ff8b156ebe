# Hyperparameters for rl-zoo3's front end (python -m agents.zoo ..., see agents/zoo.py), one entry
# per environment id, in rl-zoo3's format (its hyperparams/ALGO.yml). The values are those of
# configs/agents/maskable-ppo.yaml, so `python -m agents.zoo --algo ppo_mask` and
# `hale-env train --algo maskable-ppo` start from the same settings; an Optuna study
# (`-optimize`) samples PPO's space around them (rl-zoo3's sample_ppo_params). The scenario
# goes in as an env kwarg: --env-kwargs scenario:"'day-cruise'".
hale_env/StarNav-v0: &maskable-ppo
  policy: MlpPolicy
  n_envs: 2
  n_timesteps: 300000
  n_steps: 512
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
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"
hale_env/StarNavManoeuvre-v0: *maskable-ppo
hale_env/StarNavJoint-v0: *maskable-ppo
