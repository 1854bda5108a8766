# The keys of a scenario file that no node parameter holds, each declared once (format:
# heli_runtime/param_schema.py). A scenario key that becomes a node parameter (physics_rate, k, the
# reference, the noise, ...) is checked by that parameter's declaration in its node's file instead.
node: scenario
executable: ''
description: one closed-loop run (heli_offline.scenario)
parameters:
  duration:
    type: double
    default: 100.0
    unit: s
    description: flight time (the paper's run is 100 s)
    validation: {bounds: [0.0, 1.0e+7], exclusive_minimum: true}
  controller.law:
    type: string
    default: rise
    description: >-
      the control law, by its registered name (heli_control.laws.registry: rise, super_twisting); its gains
      are the keys controller.<gain> it declares
  controller.variant:
    type: string
    default: rise
    description: >-
      rise: the law with the scenario's gains; d_identity: D = I (no SDU sign correction); pid: beta = 0
      (the RISE term off)
    validation: {one_of: [rise, d_identity, pid]}
  noise.enabled:
    type: bool
    default: true
    description: false flies on the true state (the other noise keys are kept for later)
  disturbance.enabled:
    type: bool
    default: true
    description: false flies without the additive disturbance (the other keys are kept for later)
  actuators.enabled:
    type: bool
    default: true
    description: >-
      with an actuators section, false flies on ideal actuators (the other keys are kept for later); its
      other keys are the plant's actuator_* parameters (time_constant, rate_limit, travel, dead_band, mixer)
  metrics.window:
    type: double
    default: 20.0
    unit: s
    description: the steady-state window the RMS and maximum figures are taken over (the last seconds)
    validation: {bounds: [0.0, 1.0e+7], exclusive_minimum: true}
