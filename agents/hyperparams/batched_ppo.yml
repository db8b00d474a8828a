# PPO of the batched trainer (train.py --trainer batched; agents/batched_trainer.py): rsl_rl's PPO on
# hundreds of learning slots of the batched core at once, few large minibatches. Same block convention as ppo.yml;
# override any key with --hyperparams KEY=VALUE (unknown keys refused by name).
LeaderFollower-v0:
  n_envs: 256                # episodes per batch (2 learning slots each for agent=shared: 512 slots)
  n_timesteps: 1000000
  num_steps_per_env: 16      # rollout length per slot: 16 x 512 = 8 192 transitions per update, as ppo.yml's
  num_learning_epochs: 3     # at 1 M transitions, seed 0: validation 0.126 rad/s with 3 epochs, 0.145 with 5
  num_mini_batches: 2        # 4 096 transitions per minibatch
  stagger: true              # the first episodes end at random times: the slots see every second of a scenario
  gamma: 0.98                # as ppo.yml: horizon ~0.5 s at 100 Hz
  lam: 0.95
  learning_rate: 1.0e-3      # start; adapted to the KL (schedule adaptive, desired_kl)
  schedule: adaptive
  desired_kl: 0.01
  clip_param: 0.2
  entropy_coef: 0.0
  value_loss_coef: 1.0
  use_clipped_value_loss: true
  max_grad_norm: 1.0
  net_arch: [64, 64]         # actor and critic, each
  activation: tanh           # as SB3's MlpPolicy (the export maps the layers one to one)
  log_std_init: -2.0         # as ppo.yml's policy_kwargs
  normalize: {norm_obs: true, norm_reward: true}
