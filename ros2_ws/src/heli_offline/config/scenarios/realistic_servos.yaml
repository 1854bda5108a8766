# The paper's scenario (paper.yaml, whose comments explain each key) flown through servo dynamics:
# every servo command reaches the rotor through a dead band, a first-order lag, a rate limit and a travel
# limit, on a 120-degree CCPM swashplate (docs/actuators.md: the figures and where they come from).
name: realistic_servos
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
actuators:
  # The keys left out take the plant node's declared defaults (heli_sim/config/parameters/plant_simulator.yaml);
  # written out here. Per channel [lon, lat, ped]; with ccpm120 lon's figures are the front swashplate
  # servo's and lat's the two side servos'.
  time_constant: [0.025, 0.025, 0.025]   # s: first-order lag, 40 rad/s servo bandwidth; 0: none
  rate_limit: [13.3, 13.3, 133.0]        # servo units/s: 60 deg of servo arm in 0.1 s; 0: none
  travel: [1.0, 1.0, 10.0]               # servo units: |position| <= travel (45 deg of servo arm)
  dead_band: [0.004, 0.004, 0.04]        # servo units: 2 us of a +-500 us pulse; 0: none
  mixer: ccpm120                         # none | ccpm120
metrics:
  window: 20.0           # s: steady-state figures over the last `window` seconds
  divergence_limit_deg: 80.0   # |phi|, |theta| or |psi| beyond this (or a non-finite state) is a divergence
