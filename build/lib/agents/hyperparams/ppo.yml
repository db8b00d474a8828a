# PPO for the leader–follower chain (rl-baselines3-zoo convention: one block per env id).
# Override any key on the command line: train.py --algo ppo --hyperparams n_steps=512 gamma=0.99
LeaderFollower-v0:
  n_envs: 16             # episodes per batch; each gives one learning slot per learning robot
  n_timesteps: 1000000
  policy: MlpPolicy
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.98            # horizon ~0.5 s at 100 Hz: the tracking time scale
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}
  normalize: {norm_obs: true, norm_reward: true}
