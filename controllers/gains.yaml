procedure: 'scripts/tune_gains.py: grid then x{0.7,1,1.4} refinement on the paper
  scenario; admissible if not failed, torque total variation <= 3.0 x nominal-fl(k=20)
  and linear feedback bandwidth <= 60.0 rad/s; best primary score wins.'
reference_torque_variation: 0.135252
gains:
  nominal-fl:
    k: 60.0
  neurorobust:
    k: 40.0
    lam: 105.0
    gamma: 10000.0
  neurorobust-paper:
    k: 40.0
    lam: 105.0
    gamma: 10000.0
  neurorobust-sp:
    k: 56.0
    lam: 70.0
    gamma: 1.4
  pid:
    kp: 60.0
    ki: 1260.0
    kd: 0.028
  adrc:
    omega_c: 60.0
    omega_o: 336.0
  dob:
    k: 60.0
    l: 150.0
  smc:
    k: 10.0
    eta: 10.0
    phi: 0.2
  super-twisting:
    k: 56.0
    k1: 1.0
    k2: 140.0
    phi: 0.07
scores:
  nominal-fl:
    score: 0.047108
    torque_variation: 0.136558
  neurorobust:
    score: 0.001909
    torque_variation: 0.211248
  neurorobust-paper:
    score: 0.001909
    torque_variation: 0.211248
  neurorobust-sp:
    score: 0.001595
    torque_variation: 0.174421
  pid:
    score: 0.004936
    torque_variation: 0.153895
  adrc:
    score: 0.001858
    torque_variation: 0.151376
  dob:
    score: 0.001538
    torque_variation: 0.172162
  smc:
    score: 0.047108
    torque_variation: 0.136558
  super-twisting:
    score: 0.004794
    torque_variation: 0.341
