# The paper's scenario (Rodriguez-Castellanos et al. 2024, Section 4; docs/model.md §5).
name: paper
duration: 60.0            # s
control_dt: 0.01          # s; 100 Hz zero-order hold (docs/model.md §7)
physics_dt: 0.001         # s; RK4 sub-steps, 10 per control step
torque_limit: 0.05        # N·m per wheel; the paper's peak torques are about 6 mN·m
followers: 1
reference:
  kind: lissajous         # docs/model.md §3: keeps vd > 0 and wheel speeds in about 2.5–10 rad/s
  amplitude: [1.0, 0.5]   # m
  frequency: [0.20944, 0.41888]   # rad/s: periods of 30 s and 15 s
  phase: [0.0, 0.0]
params: {}                # Table 1 nominal
events:
  - {start: 10.0, end: 20.0, agents: all, params: {M: 4.4}}                      # Table 1 "variation"
  - {start: 30.0, end: 40.0, agents: all, disturbance: {right: 7.5, left: 0.0}}  # rad/s² on the right wheel
sensor_noise: 0.0
measurement_delay: 0
seed: 0
