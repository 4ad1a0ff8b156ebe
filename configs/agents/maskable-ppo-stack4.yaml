# MaskablePPO on the last four observations side by side (frame_stack: 4, SB3's VecFrameStack; a
# loaded model stacks its observations itself, agents.sb3.FrameStack): the hyperparameters of
# maskable-ppo.yaml otherwise. The observation is the present (the filter's sigmas, the sky, the
# route offsets); four of them give the policy the last three minutes' trend, how the errors
# answered the last sensor sets and manoeuvres, which sb3-contrib's recurrent PPO cannot learn
# with the action masks. Measured in the README ("Frame-stacked").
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
  frame_stack: 4
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
