# Internal state of the RISE/SDU attitude controller at one control tick (eqs. 14-17, 24, 25).
# header.stamp is the time of the control tick; all vectors are ordered [roll, pitch, yaw].

std_msgs/Header header
# Control tick index since the last activation or reset (0 at t0).
uint64 tick
# t0: time of the first tick after activation or reset.
builtin_interfaces/Time t0
# e1 = eta_r - eta, rad.
float64[3] e1
# e2 = d(e1)/dt + e1, rad/s (numerically: rad/s + rad).
float64[3] e2
# e2(t0), rad/s.
float64[3] e2_initial
# Integral of e2 from t0 to this tick (forward Euler), rad.
float64[3] integral_e2
# Pi: integral of beta * Sgn(e2), servo units.
float64[3] pi
# Sign matrix D of the SDU decomposition g = S D U (diagonal entries, each +1 or -1).
float64[3] d
# Gains in use at this tick (diagonal entries).
float64[3] k
float64[3] beta
float64[3] alpha
# Anti-windup limit in use at this tick (servo units per axis; 0: off).
float64[3] windup_limit
# Servo command computed at this tick: [delta_lon, delta_lat, delta_ped], servo units.
float64[3] delta
