# Gain tuning: K, beta, alpha per axis by differential evolution, against the mean over 32 uncertain
# runs (the robustness study's draws, 20 s each) of the weighted RMS |e1| plus servo effort, with a
# divergence penalty; validated on 100 held-out draws. 13 generations of 36 candidates (about 300 000
# simulated seconds: minutes on the compiled core with two workers). Writes tuned_gains.yaml
# (./heli offline --gains) and rise_controller.params.yaml (ROS parameter file). Run: ./heli study tune
# K_yaw stops at 6: above it the yaw loop at 500 Hz diverges on some high-rotor-speed draws of this
# envelope (a search up to 15 found K_yaw 13, which the held-out check caught diverging at 56.9 rad/s).
kind: tune
name: tune
description: >-
  K, beta, alpha (alpha >= 1/2) by differential evolution; cost = mean over 32 uncertain 20 s runs of
  RMS|e1| roll + pitch + yaw [deg] + 0.01 x servo RMS, diverged runs 100-200; held-out validation on 100 draws.
scenario: paper
seed: 11
runs: 32
validation_runs: 100
set:
  duration: 20.0
  metrics.window: 10.0
draws:
  model.*: {relative: 20}
  model.rotor_speed: {uniform: [20.0, 60.0]}
  noise.snr_db: {uniform: [40.0, 60.0]}
  disturbance.seed: {integer: [0, 1000000]}
  noise.seed: run_seed
search:
  controller.k[0]: [0.5, 10.0]
  controller.k[1]: [0.5, 10.0]
  controller.k[2]: [0.5, 6.0]
  controller.beta[0]: [0.0, 10.0]
  controller.beta[1]: [0.0, 10.0]
  controller.beta[2]: [0.0, 15.0]
  controller.alpha[0]: [0.5, 3.0]
  controller.alpha[1]: [0.5, 3.0]
  controller.alpha[2]: [0.5, 3.0]
cost:
  weights: [1.0, 1.0, 1.0]
  effort: 0.01
  divergence_penalty: 100.0
optimizer:
  maxiter: 12
  popsize: 4
  tol: 0.001
