# The paper's reference and plant with no perturbation at all: the sanity case.
name: nominal
duration: 60.0
control_dt: 0.01
physics_dt: 0.001
torque_limit: 0.05
followers: 1
reference: {kind: lissajous, amplitude: [1.0, 0.5], frequency: [0.20944, 0.41888], phase: [0.0, 0.0]}
params: {}
events: []
sensor_noise: 0.0
measurement_delay: 0
seed: 0
