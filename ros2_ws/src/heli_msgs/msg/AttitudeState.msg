# Attitude and Euler-angle rates of the helicopter (true state from the plant, or measured state after
# sensor-noise injection). header.stamp is the simulation time the state holds at; header.frame_id
# names the world frame the Euler angles are taken in.

uint8 STATUS_OK = 0
# The plant declared a crash (attitude beyond its limit or a numerical blow-up) and stopped integrating.
uint8 STATUS_CRASHED = 1

std_msgs/Header header
# eta = [phi, theta, psi]: roll, pitch, yaw Euler angles (roll-pitch-yaw convention), rad.
float64[3] eta
# eta_dot: time derivatives of eta, rad/s.
float64[3] eta_dot
# Plant tick index this state belongs to (0 at the initial state); lets lockstep peers match a command
# to the tick it was computed for.
uint64 tick
uint8 status
