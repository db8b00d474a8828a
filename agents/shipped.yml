# The learned designs trained with seeds 0, 1 and 2 by `python scripts/train_shipped.py` (keys:
# agents.train_config.TrainConfig fields) and shipped in agents/pretrained/: a seed ships only when its kept model
# is past step 0 (neurorobust-lp+ppo and formation-pid+ppo kept step 0 on every seed and are not shipped; pid+ppo
# ships seeds 0 and 2: docs/reinforcement-learning.md, "Shipped models").  The interface is the one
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
# The paper's structure with an offline learner in place of the RHONN: a residual over nominal FL.  What nominal
# FL misses, −An⁻¹(ξ − b_n)/τ_max, reaches 0.45 (99 % of the steps) on the 16 validation episodes along nominal FL's
# own path (experiments/residual_need.py), so β = 0.5 was the first choice; the levers of docs/results/residual_floor.md
# (python experiments/ppo_floor.py --design nominal-fl+ppo, seed 0, 1.5 M steps) found that it capped the episodes
# where a large disturbance meets a heavy robot (validation 0.0766 at β 0.5, 0.0528 at β 1.0, 0.0520 with σ 0.02).
nominal-fl+ppo:
  algo: ppo
  residual: nominal-fl
  residual_scale: 1.0
  timesteps: 1500000
  eval_episodes: 16
  hyperparams: {learning_rate: lin_3e-4, init_log_std: -1.0}
  interface: {observation: tracking, action: accel, reward: log, sigma: 0.02}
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
