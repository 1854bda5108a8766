# Actual servo inputs of the helicopter, in normalised servo units (the flapping gains A_lon, B_lat
# convert them to rad). header.stamp is the time of the control tick that computed the command.

uint8 MODE_ACTIVE = 0
# Failsafe or inactive controller: neutral servo command (all zero).
uint8 MODE_NEUTRAL = 1

std_msgs/Header header
# Elevator (longitudinal cyclic) servo input.
float64 delta_lon
# Aileron (lateral cyclic) servo input.
float64 delta_lat
# Rudder (tail-rotor pedal) servo input.
float64 delta_ped
# Stamp and plant tick of the measured state this command was computed from (latency, lockstep).
builtin_interfaces/Time measurement_stamp
uint64 measurement_tick
uint8 mode
