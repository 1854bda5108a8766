# Parameters of the heli_foxglove node (executable heli_foxglove), each declared once (format:
# heli_runtime/param_schema.py). All are fixed at start-up.
node: heli_foxglove
executable: heli_foxglove
description: serves the stack's streams to Foxglove over WebSocket (foxglove-sdk), named as a bag's topics
parameters:
  host:
    type: string
    default: 127.0.0.1
    description: >-
      address the WebSocket server binds to; the default serves this machine only, 0.0.0.0 every
      interface (anyone who reaches the port sees the flight and its parameters)
    read_only: true
  port:
    type: integer
    default: 8765
    description: TCP port of the WebSocket server (Foxglove's default 8765); 0 lets the system choose a free one
    read_only: true
    validation: {bounds: [0, 65535]}
  rate:
    type: double
    default: 25.0
    unit: Hz
    description: >-
      rate the 500 Hz streams (true_state, reference, servo_command, the law's internals, tracking_error)
      are thinned to: the first sample of each period of 1/rate by its stamp; 0: every sample. The poses
      (pose_rate of their publishers, 50 Hz) too, when rate is lower: 25 Hz sends every other one
    read_only: true
    validation: {bounds: [0.0, 100000.0]}
  max_wall_rate:
    type: double
    default: 30.0
    unit: Hz
    description: >-
      at most this many of rate's periods per second of wall time, in bursts of up to 3, the same periods
      on every stream: a lockstep run faster than real time otherwise sends rate Hz of its simulated time
      (250 messages per channel and wall second at 10x); in real time below this rate it refuses none;
      0: no limit
    read_only: true
    validation: {bounds: [0.0, 100000.0]}
  stream_reliability:
    type: string
    default: reliable
    description: >-
      QoS reliability of the subscriptions to the stack's data streams: the stack's own stream_reliability
      (a reliable subscription does not match best-effort publishers)
    read_only: true
    validation: {one_of: [reliable, best_effort]}
  wait_for_client:
    type: double
    default: 0.0
    unit: s
    description: >-
      at start-up, wait up to this long for a client to subscribe (then 0.5 s more for its other
      subscriptions) before the node goes on; in the one-process lockstep run the flight starts after it
    read_only: true
    validation: {bounds: [0.0, 3600.0]}
