# Actual servo inputs of the helicopter, in normalised servo units (the flapping gains A_lon, B_lat
# convert them to rad). header.stamp is the time of the control tick that computed the command.

uint8 MODE_ACTIVE = 0
# Failsafe or inactive controller: the controller's neutral command (neutral_mode).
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
# Stamp of the reference this command was computed from (the newest accepted one; in lockstep equal to
# measurement_stamp): with measurement_stamp, what the regression replay of a real-time bag pairs each
# command with. A neutral command carries those of the newest accepted inputs (zero before any).
builtin_interfaces/Time reference_stamp
uint8 mode

# Authentication (heli_runtime.signing, modelled on MAVLink 2 message signing). signature is the keyed
# BLAKE2s-64 MAC, under the 32-byte key of the command_key_file parameter, of the type's tag and the
# serialized command (heli_runtime.wire's CDR bytes, zero padding) before this field: every field above,
# link_id and signature_timestamp included. Its 8 bytes are the field's bytes on the wire.
# signature_timestamp: 48 bits, units of 10 us, strictly increasing per link (replay protection).
# All three are 0 on an unsigned command.
uint8 link_id
uint64 signature_timestamp
uint64 signature
