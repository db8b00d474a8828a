# The learned policies shipped in agents/pretrained/, each trained with seeds 0, 1 and 2 by
# `python scripts/train_shipped.py` (keys: agents.train_config.TrainConfig fields).  The interface is the one
# the ablation in docs/results/interface_ablation.md chose (tracking observation, accelerations through
# the nominal An⁻¹, log reward); residuals start at their base (zeroed output layer, see agents/initialization.py).
ppo:
  algo: ppo
  timesteps: 1500000
  hyperparams: {learning_rate: lin_3e-4}   # annealed to 0: the 0.03 rad/s floor of a constant rate drops (see README)
  interface: {observation: tracking, action: accel, reward: log}
neurorobust-lp+ppo:
  algo: ppo
  residual: neurorobust-lp
  timesteps: 1500000
  eval_episodes: 16
  interface: {observation: tracking, action: accel, reward: log}
# The paper's structure with an offline learner in place of the RHONN: a residual over nominal FL.  β = 0.5
# because what nominal FL misses, −An⁻¹(ξ − b_n)/τ_max, reaches 0.45 (99 % of the steps) and 0.50 (max) on the
# 16 validation episodes, of which β = 0.05 covers 63 % and 0.25 88 % (scripts/residual_need.py); the pilots
# (seed 0, 1.5 M steps, validation): β = 0.25 0.116, β = 0.5 0.077 with log σ₀ = −1 (0.086 with −2, 0.077 with −0.5).
nominal-fl+ppo:
  algo: ppo
  residual: nominal-fl
  residual_scale: 0.5
  timesteps: 1500000
  eval_episodes: 16
  hyperparams: {learning_rate: lin_3e-4, init_log_std: -1.0}
  interface: {observation: tracking, action: accel, reward: log}
pid+ppo:
  algo: ppo
  residual: pid
  timesteps: 1500000
  eval_episodes: 16
  interface: {observation: tracking, action: accel, reward: log}
# The formation task (scenarios with task: formation, the formation-heldout family's training seeds, 30 s):
# the followers learn, the leader is driven by PID.  A command-level residual: the policy corrects the
# l–ψ law's follower velocity (±0.2 × (0.6 m/s, 3 rad/s)) over PID's wheel tracking, starting at the law
# (zeroed output layer).  Learning the whole formation layer from scratch (velocity:pid, β = 1) did not
# reach the law in 1.5 M steps (README, Formation keeping), so it is not shipped.
formation-pid+ppo:
  algo: ppo
  task: formation
  agent: follower
  driver: pid
  residual: formation:pid
  residual_level: command
  residual_scale: 0.2
  timesteps: 1500000
  eval_episodes: 16
  hyperparams: {gamma: 0.99}
  interface: {observation: tracking, action: torque, reward: log}
