procedure: 'agents/gain_tuning.py (scripts/tune_gains.py): Optuna over each controller''s
  declared search space (its search_space), 8 trials (the RL search''s), TPE sampler
  seed 0, median pruner (3 start-up trials, reports after 1/4, 1/2 and all episodes),
  the first trial the previous procedure''s gains (controllers/gains_paper.yaml);
  objective the IQM of the capped score over 16 validation episodes of the training
  family (envs.randomize.VALIDATION_SEEDS, never the heldout seeds); admissible if
  the torque total variation <= 3 x nominal-fl(k=20)''s on the same episodes and the
  class''s declared margins hold (neurorobust-lp: 2 steps of delay, actuator gain
  x3, both; each not failing and scoring <= 0.135 on the paper scenario); lowest objective
  wins.'
gains:
  nominal-fl:
    k: 30.0
  pid:
    kp: 30.0
    ki: 560.0
    kd: 0.028
  adrc:
    omega_c: 13.84
    omega_o: 52.51
  dob:
    k: 13.37
    l: 29.57
  smc:
    k: 20.16
    eta: 3.707
    phi: 0.09746
  super-twisting:
    k: 28.87
    k1: 3.966
    k2: 83.74
    phi: 0.0364
  neurorobust:
    k: 14.0
    lam: 50.0
    gamma: 1000.0
  neurorobust-sp:
    k: 13.84
    lam: 84.26
    gamma: 0.06186
  neurorobust-lp:
    k: 10.0
    lam: 75.0
    p: 0.8
    gamma: 500.0
    gain_rate: 0.1
  lqi:
    q_int: 24380.0
tuning:
  nominal-fl: training family, 16 validation episodes x 8 trials (TPE seed 0, median
    pruner)
  pid: training family, 16 validation episodes x 8 trials (TPE seed 0, median pruner)
  adrc: training family, 16 validation episodes x 8 trials (TPE seed 0, median pruner)
  dob: training family, 16 validation episodes x 8 trials (TPE seed 0, median pruner)
  smc: training family, 16 validation episodes x 8 trials (TPE seed 0, median pruner)
  super-twisting: training family, 16 validation episodes x 8 trials (TPE seed 0,
    median pruner)
  neurorobust: training family, 16 validation episodes x 8 trials (TPE seed 0, median
    pruner); no trial admissible, paper-scenario gains kept
  neurorobust-sp: training family, 16 validation episodes x 8 trials (TPE seed 0,
    median pruner)
  neurorobust-lp: training family, 16 validation episodes x 8 trials (TPE seed 0,
    median pruner)
  lqi: training family, 16 validation episodes x 8 trials (TPE seed 0, median pruner)
scores:
  nominal-fl:
    validation_iqm: 0.178606
    validation_failure_rate: 0.0
    torque_variation: 3.965264
    paper_score: 0.090336
  pid:
    validation_iqm: 0.048274
    validation_failure_rate: 0.0
    torque_variation: 4.150443
    paper_score: 0.010349
  adrc:
    validation_iqm: 0.041222
    validation_failure_rate: 0.0
    torque_variation: 2.851337
    paper_score: 0.013072
  dob:
    validation_iqm: 0.03998
    validation_failure_rate: 0.0
    torque_variation: 4.714931
    paper_score: 0.010117
  smc:
    validation_iqm: 0.18683
    validation_failure_rate: 0.0
    torque_variation: 7.048155
    paper_score: 0.06523
  super-twisting:
    validation_iqm: 0.065942
    validation_failure_rate: 0.0
    torque_variation: 7.469575
    paper_score: 0.007151
  neurorobust:
    validation_iqm: 0.507799
    validation_failure_rate: 0.0
    torque_variation: 43.852923
    paper_score: 0.005028
  neurorobust-sp:
    validation_iqm: 0.057744
    validation_failure_rate: 0.0
    torque_variation: 2.402079
    paper_score: 0.033783
  neurorobust-lp:
    validation_iqm: 0.042259
    validation_failure_rate: 0.0
    torque_variation: 2.486976
    paper_score: 0.017214
  lqi:
    validation_iqm: 0.059985
    validation_failure_rate: 0.0
    torque_variation: 2.409531
    paper_score: 0.023999
