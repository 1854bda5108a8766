# Controller variants on identical draws of the robustness study's uncertainty: RISE with the SDU sign
# matrix, the same law with D = I, PID (beta = 0), RISE with the gains of the tuning study
# (gains/tuned_gains.yaml, copied from the output of ./heli study tune), and the super-twisting law with
# its declared defaults (its own tuning study's result). Run: ./heli study compare
kind: compare
name: compare
description: >-
  RISE/SDU, RISE with D = I, PID (beta = 0), RISE with tuned gains and super-twisting on the same 200 draws (model
  constants +-20 %, rotor speed 20-60 rad/s, SNR 40-60 dB, disturbance and noise seeds), 100 s at 500 Hz.
scenario: paper
seed: 2027
runs: 200
draws:
  model.*: {relative: 20}
  model.rotor_speed: {uniform: [20.0, 60.0]}
  noise.snr_db: {uniform: [40.0, 60.0]}
  disturbance.seed: {integer: [0, 1000000]}
  noise.seed: run_seed
variants:
  rise_sdu: {}
  d_identity: {controller.variant: d_identity}
  pid: {controller.variant: pid}
  rise_tuned: {gains: gains/tuned_gains.yaml}
  super_twisting: {controller.law: super_twisting}
