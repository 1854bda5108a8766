# Parameters of the heli_recorder node (executable heli_record), each declared once (format:
# heli_runtime/param_schema.py). All are fixed at start-up.
node: heli_recorder
executable: heli_record
description: records the stack into a rosbag2 bag (MCAP storage)
parameters:
  output:
    type: string
    default: ''
    description: "bag folder to create (must not exist); empty: bags/heli_<date>_<time>"
    read_only: true
  topics:
    type: string_array
    default: [default]
    description: "topics to record; 'default': the stack's topics, /clock, /parameter_events, /diagnostics"
    read_only: true
  stream_reliability:
    type: string
    default: reliable
    description: >-
      QoS reliability of the subscriptions to the stack's five data streams, made at start-up: the
      stack's own stream_reliability (a reliable subscription does not match best-effort publishers);
      other topics follow what their publishers offer
    read_only: true
    validation: {one_of: [reliable, best_effort]}
  stamp_source:
    type: string
    default: system
    description: >-
      log time of a message: system (receive time) or clock (the newest recorded /clock: simulated time,
      deterministic in lockstep)
    read_only: true
    validation: {one_of: [system, clock]}
  chunk_size:
    type: integer
    default: 65536
    unit: bytes
    description: MCAP chunk size; a chunk is written and flushed once this full (bounds what a SIGKILL loses)
    read_only: true
    validation: {bounds: [1024, 67108864]}
  max_chunk_age:
    type: double
    default: 0.5
    unit: s
    description: wall time after which a partly filled chunk is written anyway
    read_only: true
    validation: {bounds: [0.01, 3600.0]}
  scenario:
    type: string
    default: ''
    description: scenario name or YAML path stored in custom_data (with its seeds)
    read_only: true
  timing:
    type: string
    default: ''
    description: >-
      timing mode of the recorded stack, stored in custom_data; empty: not stored (readers infer it)
    read_only: true
    validation: {one_of: ['', lockstep, realtime]}
  custom_data:
    type: string
    default: ''
    description: JSON object of further custom_data entries
    read_only: true
  true_state_last:
    type: bool
    default: false
    description: >-
      subscribe to true_state only once this recorder has matched a publisher of each of measured_state,
      reference, servo_command and a law's internals (at most 30 s; then at once, with a warning): a
      lockstep plant whose tick 0 waits for this recorder (lockstep_start_subscribers) then starts when
      the recorder receives every stream, so the bag holds every stream from tick 0
    read_only: true
