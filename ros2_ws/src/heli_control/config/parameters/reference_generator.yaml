# Parameters of the reference_generator node, each declared once (format: heli_runtime/param_schema.py).
# The defaults are the paper's section 7 reference; heli_control.reference and the scenarios read them.
node: reference_generator
executable: reference_generator
description: publishes the attitude reference eta_r and its first two derivatives
parameters:
  timing_mode:
    type: string
    default: lockstep
    description: "lockstep: one reference per /clock tick of the rate; realtime: a timer"
    read_only: true
    validation: {one_of: [lockstep, realtime]}
  rate:
    type: double
    default: 500.0
    unit: Hz
    description: "publication rate (lockstep: the control rate or a multiple of it)"
    read_only: true
    validation: {bounds: [0.1, 100000.0]}
  lockstep_lookahead_ticks:
    type: integer
    default: 1
    unit: periods
    description: >-
      lockstep: on a /clock at time t, the references of every tick of this rate in [t, t + n periods)
      not published yet go out at once (the reference depends on time alone); 1: the tick of t only.
      Set it to the plant's lockstep_clock_ticks when /clock comes every n ticks (at most 16: the
      controller holds the 16 newest references)
    read_only: true
    validation: {bounds: [1, 16]}
  shape:
    type: string
    default: sine
    description: >-
      sine: offset + amplitude sin(frequency t + phase); smooth_step: C^3 step from initial to final over
      [start, start + step_duration]; constant: value
    read_only: true
    validation: {one_of: [sine, smooth_step, constant]}
  amplitude:
    type: double_array
    default: !degrees [10.0, 15.0, 20.0]
    unit: rad
    description: sine amplitude per axis
    read_only: true
    validation: {fixed_size: 3, bounds: [-3.2, 3.2]}
  frequency:
    type: double
    default: 0.1
    unit: rad/s
    description: sine angular frequency
    read_only: true
    validation: {bounds: [1.0e-6, 1000.0]}
  phase:
    type: double
    default: 0.0
    unit: rad
    description: sine phase
    read_only: true
    validation: {bounds: [-100.0, 100.0]}
  offset:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: rad
    description: sine offset per axis
    read_only: true
    validation: {fixed_size: 3, bounds: [-3.2, 3.2]}
  initial:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: rad
    description: smooth_step start value
    read_only: true
    validation: {fixed_size: 3, bounds: [-3.2, 3.2]}
  final:
    type: double_array
    default: !degrees [5.0, 5.0, 10.0]
    unit: rad
    description: smooth_step end value
    read_only: true
    validation: {fixed_size: 3, bounds: [-3.2, 3.2]}
  start:
    type: double
    default: 1.0
    unit: s
    description: smooth_step start time
    read_only: true
    validation: {bounds: [-1.0e+6, 1.0e+6]}
  step_duration:
    type: double
    default: 4.0
    unit: s
    description: smooth_step blend duration
    read_only: true
    validation: {bounds: [1.0e-3, 1.0e+6]}
  value:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: rad
    description: constant reference
    read_only: true
    validation: {fixed_size: 3, bounds: [-3.2, 3.2]}
  pose_rate:
    type: double
    default: 50.0
    unit: Hz
    description: >-
      rate of reference_pose (geometry_msgs/PoseStamped of eta_r, position zero, for RViz and Foxglove):
      the reference of every n-th tick of rate, n the nearest integer to rate / pose_rate (at least 1),
      stamped as that reference; 0: no pose
    read_only: true
    validation: {bounds: [0.0, 100000.0]}
  pose_frame_id:
    type: string
    default: world
    description: frame_id of reference_pose (the plant's frame_id, so that both poses share a frame)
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
  command_key_file:
    type: string
    default: ""
    description: >-
      file of the 32-byte key (mode 0600; ./heli keygen PATH), the stack's one key, with which every
      reference is signed (heli_runtime.signing); empty: references go unsigned, and a controller that
      holds a key refuses them
    read_only: true
  link_id:
    type: integer
    default: 4
    description: link id of the signed reference samples (heli_runtime.signing.LINK_IDS; tells writers with the same key apart)
    read_only: true
    validation: {bounds: [0, 255]}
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
