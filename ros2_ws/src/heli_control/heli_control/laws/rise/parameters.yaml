# Gains of the RISE/SDU law, each declared once (format: heli_runtime/param_schema.py). The sign matrix D
# is the controller node's parameter `d` (config/parameters/rise_controller.yaml), shared by every law.
# Per axis (roll, pitch, yaw); the defaults are the paper's published gains (docs/model.md).
node: rise
executable: ''
description: the RISE-type law of the paper on the servo inputs
parameters:
  k:
    type: double_array
    default: [2.8, 1.3, 4.75]
    unit: servo units/rad
    description: "K: diagonal of the linear gain, per axis (roll, pitch, yaw); > 0"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6], exclusive_minimum: true}
  beta:
    type: double_array
    default: [3.6, 1.5, 4.2]
    unit: servo units/s
    description: "beta: diagonal of the signum gain; 0 turns the RISE term off (PID of the same linear gains)"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6]}
  alpha:
    type: double_array
    default: [1.0, 1.0, 1.0]
    unit: 1/s
    description: "alpha: diagonal of the integral gain; >= 0.5 (condition (44) of the paper)"
    validation: {fixed_size: 3, bounds: [0.5, 1.0e+6]}
  windup_limit:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: servo units
    description: "anti-windup, per axis (set it to the servos' travel): where the part of the command the integral states make is beyond it and their update would push it further out, they hold (conditional integration); 0 (default): off"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6]}
