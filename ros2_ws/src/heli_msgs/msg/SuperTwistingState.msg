# Internal state of the super-twisting attitude controller at one control tick (heli_control/laws/
# super_twisting/README.md). header.stamp is the time of the control tick; vectors are [roll, pitch, yaw].

std_msgs/Header header
# Control tick index since the last activation or reset (0 at t0).
uint64 tick
# t0: time of the first tick after activation or reset.
builtin_interfaces/Time t0
# e1 = eta_r - eta, rad.
float64[3] e1
# e2 = d(e1)/dt + e1, rad/s (numerically: rad/s + rad).
float64[3] e2
# v: the integral term in this tick's command, servo units.
float64[3] v
# Sign matrix D of the SDU decomposition g = S D U (diagonal entries, each +1 or -1).
float64[3] d
# Gains in use at this tick, per axis.
float64[3] k1
float64[3] k2
float64[3] k3
float64[3] k4
# Anti-windup limit in use at this tick (servo units per axis; 0: off).
float64[3] windup_limit
# Servo command computed at this tick: [delta_lon, delta_lat, delta_ped], servo units.
float64[3] delta
