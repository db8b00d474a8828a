# TQC (sb3-contrib): SAC with a distributional critic and truncated quantiles (rl-baselines3-zoo convention).
LeaderFollower-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.98
  tau: 0.005
  ent_coef: auto
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [64, 64], n_critics: 2}
  normalize: {norm_obs: true, norm_reward: true}
  interface: {observation: tracking, action: accel, reward: log}
