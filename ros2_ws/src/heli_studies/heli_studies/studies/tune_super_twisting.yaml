# Gain tuning of the super-twisting law (heli_control/laws/super_twisting): k1..k4 per axis by
# differential evolution against the same cost, draws and validation as the RISE tuning study
# (tune.yaml), so the two laws' tuned gains are found the same way. The law's declared defaults come
# from this study's result (docs/studies.md, "Gain tuning of the super-twisting law").
# Run: ./heli study tune_super_twisting --workers 2
kind: tune
name: tune_super_twisting
description: >-
  super-twisting k1..k4 by differential evolution; cost = mean over 32 uncertain 20 s runs of RMS|e1|
  roll + pitch + yaw [deg] + 0.01 x servo RMS, diverged runs 100-200; held-out validation on 100 draws.
scenario: paper
seed: 11
runs: 32
validation_runs: 100
set:
  duration: 20.0
  metrics.window: 10.0
  controller.law: super_twisting
draws:
  model.*: {relative: 20}
  model.rotor_speed: {uniform: [20.0, 60.0]}
  noise.snr_db: {uniform: [40.0, 60.0]}
  disturbance.seed: {integer: [0, 1000000]}
  noise.seed: run_seed
search:
  controller.k1[0]: [0.01, 5.0]
  controller.k1[1]: [0.01, 5.0]
  controller.k1[2]: [0.01, 5.0]
  controller.k2[0]: [0.01, 30.0]
  controller.k2[1]: [0.01, 30.0]
  controller.k2[2]: [0.01, 30.0]
  controller.k3[0]: [0.5, 10.0]
  controller.k3[1]: [0.5, 10.0]
  controller.k3[2]: [0.5, 6.0]
  controller.k4[0]: [0.0, 20.0]
  controller.k4[1]: [0.0, 20.0]
  controller.k4[2]: [0.0, 20.0]
cost:
  weights: [1.0, 1.0, 1.0]
  effort: 0.01
  divergence_penalty: 100.0
optimizer:
  maxiter: 12
  popsize: 3
  tol: 0.001
