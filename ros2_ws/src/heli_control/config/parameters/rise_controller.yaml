# Parameters of the rise_controller node, each declared once (format: heli_runtime/param_schema.py).
# The node's descriptors and checks, the stack parameter files and docs/parameters.md come from here.
node: rise_controller
executable: rise_controller
description: the RISE/SDU attitude law as a managed (lifecycle) node
parameters:
  timing_mode:
    type: string
    default: lockstep
    description: >-
      lockstep: compute when the measurement of a plant tick and its reference are in; realtime: compute
      on each new measurement with the newest reference
    read_only: true
    validation: {one_of: [lockstep, realtime]}
  rate:
    type: double
    default: 500.0
    unit: Hz
    description: >-
      control rate: the integrators use the period 1/rate. lockstep: one step per plant tick; realtime: one
      step per new measurement, at most at this rate (a faster stream is decimated), and the failsafe
      watchdog runs at it
    read_only: true
    validation: {bounds: [1.0, 100000.0]}
  law:
    type: string
    default: rise
    description: >-
      the control law, by its registered name (heli_control.laws.registry: rise, super_twisting); the
      node declares that law's gains (heli_control/laws/<law>/parameters.yaml) beside its own
    read_only: true
  d:
    type: double_array
    default: [1.0, -1.0, -1.0]
    description: >-
      D: diagonal of the SDU sign matrix of the input gain g, each +1 or -1 (default: diag(1, -1, -1), the
      decomposition of the default model's g)
    validation: {fixed_size: 3, one_of: [-1.0, 1.0]}
  max_measurement_lag:
    type: double
    default: 0.02
    unit: s
    description: >-
      realtime: a measurement whose stamp is older than this when it arrives means a backlog (the machine
      stalled a process): every queued one is checked and counted, and only the newest is stepped on (at
      the next watchdog tick) rather than each in turn, which would answer the newest late
    validation: {bounds: [0.0, 1.0]}
  input_timeout:
    type: double
    default: 0.25
    unit: s
    description: >-
      realtime: time without an accepted measurement or reference before the failsafe (neutral servos,
      ERROR)
    validation: {bounds: [0.001, 60.0]}
  start_timeout:
    type: double
    default: 5.0
    unit: s
    description: >-
      realtime: after activation, how long the controller waits for the first accepted measurement and
      reference (without commanding: it commands once both flow) before the failsafe; streams that start
      after the controller, as under ros2 launch, take a few seconds. Once both have arrived,
      input_timeout applies
    read_only: true
    validation: {bounds: [0.001, 600.0]}
  reference_jump_limit:
    type: double
    default: 0.02
    unit: rad, rad/s
    description: >-
      largest accepted difference between a reference sample (angle and rate) and its second-order
      prediction from the previous one; a C^3 reference stays orders of magnitude below it
    validation: {bounds: [1.0e-9, 10.0]}
  neutral_mode:
    type: string
    default: hold_filtered
    description: >-
      servo command of the failsafe and of deactivation: hold_filtered (a low-pass of the recent active
      commands, time constant neutral_time_constant: model-free), centre (zeros: for the default model not
      a trim, it turns over within about 0.5 s) or trim (the values of neutral_command)
    validation: {one_of: [hold_filtered, centre, trim]}
  neutral_time_constant:
    type: double
    default: 0.5
    unit: s
    description: "hold_filtered: time constant of the first-order low-pass of the active commands"
    validation: {bounds: [0.001, 100.0]}
  neutral_command:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: servo units
    description: >-
      servo command [delta_lon, delta_lat, delta_ped] of neutral_mode trim, and of hold_filtered before
      any active command (heli_sim.models.paper.model.HelicopterModel.trim_command gives the trim of a known model)
    validation: {fixed_size: 3, bounds: [-100.0, 100.0]}
  command_auth:
    type: string
    default: "on"
    description: >-
      on: measured_state and reference samples are authenticated (signed by the sensor_noise node and the reference generator with the key of command_key_file),
      and the node refuses to start without a command_key_file; off: every finite sample is used,
      unauthenticated (an explicit opt-out, reported as WARN at start and on /diagnostics)
    read_only: true
    validation: {one_of: ["on", "off"]}
  command_key_file:
    type: string
    default: ""
    description: >-
      file of the 32-byte key (mode 0600; ./heli keygen PATH), the stack's one key: every servo command is
      signed with it, and only measurements and references signed with it, newer than the last accepted
      one of their link, are used (heli_runtime.signing); needed with command_auth on (the launchers make
      one per run)
    read_only: true
  command_max_skew:
    type: double
    default: 60.0
    unit: s
    description: >-
      largest difference between the signature timestamp of a link's first measured_state or reference sample and this node's
      wall clock (a replay to a freshly started node is refused)
    read_only: true
    validation: {bounds: [0.001, 1.0e+6]}
  link_id:
    type: integer
    default: 1
    description: link id of the signed commands (tells writers with the same key apart)
    read_only: true
    validation: {bounds: [0, 255]}
  autostart:
    type: bool
    default: true
    description: "configure and activate at start-up (false: wait for a lifecycle manager)"
    read_only: true
  frame_id:
    type: string
    default: world
    description: frame_id of the published messages
    read_only: true
  stream_reliability:
    type: string
    default: reliable
    description: >-
      QoS reliability of the data streams this node publishes and subscribes (states, reference, servo
      command, controller state; /clock stays reliable): reliable resends a lost sample, best_effort
      does not. Give every node of a stack the same value: a reliable subscriber does not match a
      best-effort publisher
    read_only: true
    validation: {one_of: [reliable, best_effort]}
  rt_priority:
    type: integer
    default: 0
    description: >-
      SCHED_FIFO priority of the node's process (1-99); 0: normal scheduling. Where the OS refuses (no
      CAP_SYS_NICE) one warning and normal scheduling (heli_runtime.realtime)
    read_only: true
    validation: {bounds: [0, 99]}
  cpu_affinity:
    type: string
    default: ''
    description: "CPUs the process runs on, like '1' or '0,2-3'; '': every CPU"
    read_only: true
  lock_memory:
    type: bool
    default: false
    description: "mlockall the process's memory after start-up; where refused (RLIMIT_MEMLOCK) one warning"
    read_only: true
  gc_mode:
    type: string
    default: auto
    description: >-
      auto: Python's automatic garbage collection; freeze: after start-up gc.freeze() and no automatic
      collection, the youngest generation collected between callbacks once per second
    read_only: true
    validation: {one_of: [auto, freeze]}
