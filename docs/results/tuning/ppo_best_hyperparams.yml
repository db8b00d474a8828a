# Best of 5 complete trials of study tune_ppo_shared (objective 0.12433: best validation
# score [rad/s] + 10 x failure rate; trial_2).
batch_size: 1024
clip_range: 0.3
ent_coef: 2.4259674980082552e-08
gae_lambda: 0.98
gamma: 0.95
learning_rate: lin_2.47621e-05
n_epochs: 10
n_steps: 256
policy_kwargs:
  log_std_init: -0.9225836418899407
  net_arch: [256, 256]
