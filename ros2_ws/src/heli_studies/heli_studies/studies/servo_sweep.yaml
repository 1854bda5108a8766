# Servo bandwidth x servo travel, for both laws, on the realistic_servos scenario (the paper's run
# through the default servos on a CCPM swashplate: rate limits and dead bands as declared). Where does
# each law diverge once the servos are slow or short? docs/studies.md, "Servo bandwidth x travel".
# Run: ./heli study servo_sweep
kind: sweep
name: servo_sweep
description: >-
  Servo time constant (every servo; bandwidth 1/tau 200 to 8.3 rad/s) x travel (cyclic f, tail 10 f
  servo units) x law (rise, super_twisting at their declared gains), realistic_servos scenario, 100 s.
scenario: realistic_servos
seed: 1
runs: 1
grid:
  actuators.time_constant:
    - [0.005, 0.005, 0.005]
    - [0.01, 0.01, 0.01]
    - [0.02, 0.02, 0.02]
    - [0.04, 0.04, 0.04]
    - [0.06, 0.06, 0.06]
    - [0.08, 0.08, 0.08]
    - [0.12, 0.12, 0.12]
  actuators.travel:
    - [0.3, 0.3, 3.0]
    - [0.4, 0.4, 4.0]
    - [0.5, 0.5, 5.0]
    - [0.6, 0.6, 6.0]
    - [0.7, 0.7, 7.0]
    - [0.8, 0.8, 8.0]
    - [1.0, 1.0, 10.0]
    - [2.0, 2.0, 20.0]
  controller.law: [rise, super_twisting]
