# The formation task on the paper's scenario: two followers keep a wedge behind the leader, which
# tracks the paper's Lissajous under the paper's mass and disturbance events (docs/model.md §5).
name: formation
duration: 60.0            # s
control_dt: 0.01          # s
physics_dt: 0.001         # s
torque_limit: 0.05        # N·m
followers: 2
reference:
  kind: lissajous
  amplitude: [1.0, 0.5]   # m
  frequency: [0.20944, 0.41888]   # rad/s
  phase: [0.0, 0.0]
params: {}
events:
  - {start: 10.0, end: 20.0, agents: all, params: {M: 4.4}}
  - {start: 30.0, end: 40.0, agents: all, disturbance: {right: 7.5, left: 0.0}}
sensor_noise: 0.0
measurement_delay: 0
seed: 0
task: formation
formation:
  shape: wedge            # follower_1 behind-left (150°), follower_2 behind-right (210°) of the leader
  spacing: 0.6            # m
  offset: 0.1             # m: each follower's reference point, ahead of its axle
  start: {separation: 0.1, bearing: 10.0, heading: 0.0}   # off the slot at t = 0 [m, deg, deg]
