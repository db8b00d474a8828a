# The gains of the paper-scenario procedure (scripts/tune_gains.py at f2790c4; neurorobust-lp: its robust
# grid on 100 validation scenarios), frozen: the NAME-papertuned ablation rows (controllers/classical.py)
# run them, and the protocol's search starts from them.  Never rewritten by scripts/tune_gains.py.
procedure: 'scripts/tune_gains.py: grid then x{0.7,1,1.4} refinement on the paper
  scenario; admissible if not failed, torque total variation <= 3.0 x nominal-fl(k=20)
  and linear feedback bandwidth <= 30.0 rad/s, and margins: no failure with 1 step
  of measurement delay nor with the actuator gain x2.0; best primary score wins. neurorobust-lp:
  grid pruned by the linear analysis (gain-ratio bound >= 3 at 1 step, >= 2 at 2 steps
  of delay), admissible if paper RMSE <= 0.25 x nominal-fl per robot and no failure
  with 2 steps of delay, actuator gain x3.0 nor both; fewest failures then lowest
  IQM on 100 validation-seed scenarios of the heldout family wins.'
reference_torque_variation: 0.135252
gains:
  nominal-fl:
    k: 30.0
  neurorobust:
    k: 14.0
    lam: 50.0
    gamma: 1000.0
  neurorobust-sp:
    k: 30.0
    lam: 70.0
    gamma: 0.35
  pid:
    kp: 30.0
    ki: 560.0
    kd: 0.028
  adrc:
    omega_c: 28.0
    omega_o: 112.0
  dob:
    k: 30.0
    l: 50.0
  smc:
    k: 10.0
    eta: 7.0
    phi: 0.35
  super-twisting:
    k: 30.0
    k1: 1.4
    k2: 100.0
    phi: 0.035
  neurorobust-lp:
    k: 10.0
    lam: 75.0
    p: 0.8
    gamma: 500.0
    gain_rate: 0.1
    sigma: 0.0001
    w_max: 100.0
    order: 1.0
    gain_eps: 25.0
    gain_max: 10.0
    gain_min: 0.25
scores:
  nominal-fl:
    score: 0.090336
    torque_variation: 0.135536
  neurorobust:
    score: 0.005028
    torque_variation: 0.153261
  neurorobust-sp:
    score: 0.004454
    torque_variation: 0.145607
  pid:
    score: 0.010349
    torque_variation: 0.159814
  adrc:
    score: 0.004523
    torque_variation: 0.143094
  dob:
    score: 0.004041
    torque_variation: 0.142542
  smc:
    score: 0.090336
    torque_variation: 0.135536
  super-twisting:
    score: 0.008872
    torque_variation: 0.385764
  neurorobust-lp:
    score: 0.017214
    torque_variation: 0.1463
    validation_iqm: 0.031834
    validation_failure_rate: 0.0
