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

# Authentication (heli_runtime.signing, as ServoCommand's): signature is the keyed BLAKE2s-64 MAC, under
# the 32-byte key of the writer's command_key_file parameter, of the type's tag and the serialized sample
# (heli_runtime.wire's CDR bytes, zero padding) before this field, link_id and signature_timestamp included. link_id names
# the writer (heli_runtime.signing.LINK_IDS); signature_timestamp: 48 bits, units of 10 us, strictly
# increasing per link (replay protection). All three are 0 on an unsigned sample.
uint8 link_id
uint64 signature_timestamp
uint64 signature
