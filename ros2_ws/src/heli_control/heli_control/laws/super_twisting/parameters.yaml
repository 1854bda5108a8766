# Gains of the super-twisting law, each declared once (format: heli_runtime/param_schema.py). The sign
# matrix D is the controller node's parameter `d` (config/parameters/rise_controller.yaml), shared by
# every law. Per axis (roll, pitch, yaw); see README.md in this folder for the law, its discrete form and
# where the defaults come from (the tune_super_twisting study, heli_studies/studies, rounded to 4 digits).
node: super_twisting
executable: ''
description: the generalised super-twisting law on the filtered error e2 = e1_dot + e1
parameters:
  k1:
    type: double_array
    default: [0.01183, 0.1272, 3.407]
    unit: servo units/(rad/s)^(1/2)
    description: "k1: gain of |e2|^(1/2) sgn(e2), per axis; > 0"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6], exclusive_minimum: true}
  k2:
    type: double_array
    default: [2.914, 6.557, 9.212]
    unit: servo units/s
    description: "k2: gain of sgn(e2) in the integral term v, per axis; > 0"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6], exclusive_minimum: true}
  k3:
    type: double_array
    default: [1.756, 2.158, 3.972]
    unit: servo units/(rad/s)
    description: "k3: linear gain on e2, per axis; 0 is the classic algorithm"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6]}
  k4:
    type: double_array
    default: [13.58, 9.591, 17.44]
    unit: servo units/(rad s)
    description: "k4: linear gain on e2 in the integral term v, per axis; 0 is the classic algorithm"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6]}
  windup_limit:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: servo units
    description: "anti-windup, per axis (set it to the servos' travel): where the part of the command the integral states make is beyond it and their update would push it further out, they hold (conditional integration); 0 (default): off"
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6]}
