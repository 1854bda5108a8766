# Attitude reference trajectory eta_r(t) and its analytic derivatives (C^3 with bounded derivatives,
# eq. 15 of the paper). header.stamp is the time t the reference is evaluated at.

std_msgs/Header header
# eta_r = [phi_r, theta_r, psi_r], rad.
float64[3] eta_r
# d(eta_r)/dt, rad/s.
float64[3] eta_r_dot
# d^2(eta_r)/dt^2, rad/s^2.
float64[3] eta_r_ddot
