# RecurrentPPO (sb3-contrib) for the leader–follower chain: PPO with an LSTM, so the policy can carry
# its own integral of the error (rl-baselines3-zoo convention).
LeaderFollower-v0:
  n_envs: 16
  n_timesteps: 1000000
  policy: MlpLstmPolicy
  n_steps: 128
  batch_size: 512
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], lstm_hidden_size: 64, log_std_init: -2.0}
  normalize: {norm_obs: true, norm_reward: true}
  interface: {observation: tracking, action: accel, reward: log}
