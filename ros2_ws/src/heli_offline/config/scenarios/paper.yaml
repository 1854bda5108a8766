# The paper's section 7 scenario as docs/model.md reads it: 100 s of the sine reference, 50 dB sensor
# noise, the random disturbance of eq. (51), the published gains. Every key is optional except where
# noted; an unknown key or a wrong type is refused with an error naming it.
name: paper
duration: 100.0          # s
physics_rate: 1000.0     # Hz, RK4 (must be an integer multiple of control_rate)
control_rate: 500.0      # Hz, zero-order hold between ticks
model: default           # a model name (a YAML file in heli_sim/heli_sim/models/*/), or a model YAML path
initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # [phi, theta, psi] rad, [rates] rad/s
controller:
  law: rise              # rise | super_twisting (heli_control/laws); its gains are controller.<gain>
  # The published gains, K = (2.8, 1.3, 4.75), beta = (3.6, 1.5, 4.2), alpha = (1, 1, 1), are the rise
  # law's declared defaults: left out here, so that `--set controller.law=super_twisting` flies that law
  # with its own defaults (a gain of the other law in the file would be refused).
  variant: rise          # rise | d_identity (the law with D = I) | pid (rise with beta = 0)
  d: auto                # auto: sign matrix of the SDU decomposition of the model's g; or [+-1, +-1, +-1]
reference:
  shape: sine            # sine | smooth_step | constant
  amplitude_deg: [10.0, 15.0, 20.0]
  frequency: 0.1         # rad/s
noise:
  snr_db: 50.0           # or sigma_eta_deg / sigma_eta_dot_deg: [3 values] each; or enabled: false
  seed: 1
disturbance:
  seed: 7                # coefficients drawn from (0, 1]; or coefficients: [[d11, d12], [d21, d22], [d31, d32]]
metrics:
  window: 20.0           # s: steady-state figures over the last `window` seconds
  divergence_limit_deg: 80.0   # |phi|, |theta| or |psi| beyond this (or a non-finite state) is a divergence
