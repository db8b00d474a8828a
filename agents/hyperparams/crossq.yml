# CrossQ (sb3-contrib): SAC without target networks, batch renormalization in actor and critic
# (rl-baselines3-zoo convention; its UTD of 1 and policy delay of 3).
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
  policy_delay: 3
  gamma: 0.98
  ent_coef: auto
  policy_kwargs: {net_arch: [64, 64]}
  normalize: {norm_obs: true, norm_reward: true}
  interface: {observation: tracking, action: accel, reward: log}
