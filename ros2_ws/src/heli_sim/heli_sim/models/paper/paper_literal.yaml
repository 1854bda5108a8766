# The paper's section 7 read literally, as printed: kept so that a user can see why it cannot be run.
# With the yaw rate in place of the rotor speed, A (and so the input gain g) is singular whenever
# psi_dot = 0, which includes the initial state: the SDU decomposition refuses it (leading minor 1).
name: paper_literal

# Inertia, Coriolis and conservative terms (M, C, G).
c0: 7.5
c1: 0.4305
c2: 3.0e-4
c3: -4.143
c4: 0.108
c5: 0.4993
c6: 6.214e-4
c7: -73.58
# Rotor terms (A, B).
c8: 3.411
c9: 0.6004
c10: 3.679
c11: -0.1525
c12: 12.01
# choice: the paper prints 1e5 (a lost minus sign in the exponent, docs/model.md).
c13: 1.0e+5
c14: 1.204e-4
c15: -2.642
# Flapping and tail-rotor gains of eq. (5).
A_lon: -0.1
A_b: -0.189
B_a: 0.368
B_lat: 0.14
K_ped: 2.16
# Printed, but they enter no equation.
A_lat: 0.0313
B_lon: 0.0138

# choice: main-rotor speed W in rad/s (constant in hover); 'yaw_rate' uses psi_dot as the paper prints.
rotor_speed: 30.0
rotor_speed_source: yaw_rate
# choice: A33 = c15 ('c15') or c15 W^2 ('c15_rotor_speed_squared', as printed).
a33: c15_rotor_speed_squared
# choice: M22 = c1 + c2 cos^2(c3 psi) ('cos_squared', consistent with C) or c1 + c2 cos(c3 psi) ('cos').
m22: cos
# choice: C_delta derived from eq. (5) ('derived') or eq. (7) as printed, row 2 swapped ('printed').
c_delta: printed
