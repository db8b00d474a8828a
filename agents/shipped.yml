# The learned policies shipped in agents/pretrained/, each trained with seeds 0, 1 and 2 by
# `python scripts/train_shipped.py` (keys: agents.training.TrainConfig fields).  The interface is the one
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
pid+ppo:
  algo: ppo
  residual: pid
  timesteps: 1500000
  eval_episodes: 16
  interface: {observation: tracking, action: accel, reward: log}
# The formation task (scenarios with task: formation, the formation-heldout family's training seeds): the
# followers learn, the leader is driven by PID.  A residual on the l–ψ law over PID, and a policy that
# learns formation keeping from the formation observation to wheel accelerations (its horizon is the
# formation's, not the wheels': γ = 0.995, 2 s).
formation-pid+ppo:
  algo: ppo
  task: formation
  agent: follower
  driver: pid
  residual: formation:pid
  timesteps: 1500000
  eval_episodes: 16
  interface: {observation: tracking, action: accel, reward: log}
formation-ppo:
  algo: ppo
  task: formation
  agent: follower
  driver: pid
  timesteps: 1500000
  eval_episodes: 16
  hyperparams: {learning_rate: lin_3e-4, gamma: 0.995}
  interface: {observation: tracking, action: accel, reward: log}
