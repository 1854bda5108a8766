# Attitude reference trajectory eta_r(t) and its analytic derivatives (C^3 with bounded derivatives,
# eq. 15 of the paper). header.stamp is the time t the reference is evaluated at.

std_msgs/Header header
# eta_r = [phi_r, theta_r, psi_r], rad.
float64[3] eta_r
# d(eta_r)/dt, rad/s.
float64[3] eta_r_dot
# d^2(eta_r)/dt^2, rad/s^2.
float64[3] eta_r_ddot

# Authentication (heli_runtime.signing, as ServoCommand's): signature is the keyed BLAKE2s-64 MAC, under
# the 32-byte key of the writer's command_key_file parameter, of the type's tag and the serialized sample
# (heli_runtime.wire's CDR bytes, zero padding) before this field, link_id and signature_timestamp included. link_id names
# the writer (heli_runtime.signing.LINK_IDS); signature_timestamp: 48 bits, units of 10 us, strictly
# increasing per link (replay protection). All three are 0 on an unsigned sample.
uint8 link_id
uint64 signature_timestamp
uint64 signature
