# TD3 for the leader–follower chain (rl-baselines3-zoo convention).
LeaderFollower-v0:
  n_envs: 4
  n_timesteps: 200000
  policy: MlpPolicy
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  train_freq: 1
  gradient_steps: 1
  gamma: 0.98
  tau: 0.005
  action_noise_std: 0.1    # Gaussian exploration noise in normalized action units
  policy_kwargs: {net_arch: [64, 64]}
  normalize: {norm_obs: true, norm_reward: true}
