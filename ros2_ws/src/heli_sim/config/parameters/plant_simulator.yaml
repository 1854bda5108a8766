# Parameters of the plant_simulator node, each declared once (format: heli_runtime/param_schema.py).
node: plant_simulator
executable: plant_simulator
description: integrates the helicopter's attitude model (RK4) and publishes the true state
parameters:
  timing_mode:
    type: string
    default: lockstep
    description: "lockstep: the plant owns /clock and waits for each command; realtime: wall-clock timers"
    read_only: true
    validation: {one_of: [lockstep, realtime]}
  physics_rate:
    type: double
    default: 1000.0
    unit: Hz
    description: RK4 integration rate
    read_only: true
    validation: {bounds: [1.0, 100000.0]}
  state_rate:
    type: double
    default: 500.0
    unit: Hz
    description: >-
      rate of the published true state; physics_rate must be an integer multiple of it. In lockstep this
      is the control tick rate.
    read_only: true
    validation: {bounds: [1.0, 100000.0]}
  model:
    type: string
    default: default
    description: model name (a constant set in heli_sim/models/*/, e.g. default) or the path of a model YAML
    read_only: true
  disturbance_seed:
    type: integer
    default: 7
    description: >-
      seed of the f_d coefficients drawn from (0, 1]; -1: no disturbance; with
      disturbance_coefficients given, only their label (when they are its draw)
    read_only: true
    validation: {bounds: [-1, 4294967295]}
  disturbance_coefficients:
    type: double_array
    default: [0.0]
    unit: N m
    description: "explicit f_d coefficients [d11, d12, d21, d22, d31, d32]; [0.0] (one value): use disturbance_seed"
    read_only: true
    validation: {fixed_size: 6, bounds: [-1.0e+3, 1.0e+3], unset: [0.0]}
  disturbance_frequency:
    type: double
    default: 10.0
    unit: rad/s
    description: f_d sine frequency
    read_only: true
    validation: {bounds: [0.0, 1.0e+4]}
  initial_state:
    type: double_array
    default: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    unit: rad, rad/s
    description: "initial [phi, theta, psi] and rates"
    read_only: true
    validation: {fixed_size: 6, bounds: [-100.0, 100.0]}
  duration:
    type: double
    default: 0.0
    unit: s
    description: "simulated time after which the plant stops advancing; 0: forever"
    read_only: true
    validation: {bounds: [0.0, 1.0e+7]}
  attitude_limit:
    type: double
    default: !degrees 80.0
    unit: rad
    description: >-
      |phi|, |theta| or |psi| beyond this, or a non-finite state, is a crash: the plant stops integrating
    validation: {bounds: [0.01, 1.56]}
  command_delay_ticks:
    type: integer
    default: 0
    unit: state periods
    description: >-
      transport delay between the controller and the plant: the command received for tick k is applied
      over tick k + n (neutral servos before); lockstep: exactly n control ticks, as the offline
      simulation's scenario key transport_delay_ticks; realtime: the command held at a state tick is
      applied n state ticks later
    read_only: true
    validation: {bounds: [0, 10000]}
  actuators:
    type: bool
    default: false
    description: >-
      true: the servo commands reach the rotor through the servo model (heli_sim.actuators, docs/actuators.md:
      per servo dead band, first-order lag, rate limit and travel, updated every physics step, optionally a
      CCPM swashplate); false: ideal actuators, each command applied at once and without limit (the
      actuator_* parameters are then not used)
    read_only: true
  actuator_time_constant:
    type: double_array
    default: [0.025, 0.025, 0.025]
    unit: s
    description: "servo time constant of the first-order lag per channel [lon, lat, ped]; 0: no lag"
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 10.0]}
  actuator_rate_limit:
    type: double_array
    default: [13.3, 13.3, 133.0]
    unit: servo units/s
    description: "largest servo speed per channel [lon, lat, ped]; 0: no rate limit"
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6]}
  actuator_travel:
    type: double_array
    default: [1.0, 1.0, 10.0]
    unit: servo units
    description: "servo travel per channel [lon, lat, ped]: |position| is held within it (saturation)"
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 1.0e+6], exclusive_minimum: true}
  actuator_dead_band:
    type: double_array
    default: [0.004, 0.004, 0.04]
    unit: servo units
    description: >-
      servo dead band per channel [lon, lat, ped]: a command within it of the servo's last accepted
      command does not move the servo; 0: none
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 100.0]}
  actuator_mixer:
    type: string
    default: none
    description: >-
      none: one servo per channel; ccpm120: delta_lon and delta_lat drive three swashplate servos 120 degrees
      apart (collective 0), the servo figures of lon for the first and of lat for the other two; delta_ped
      has its own servo
    read_only: true
    validation: {one_of: [none, ccpm120]}
  realtime_max_backlog:
    type: double
    default: 0.02
    unit: s
    description: >-
      realtime: the longest lag that one timer call catches up on, integrating and publishing every state
      tick due (the loop runs open-loop on the held command meanwhile, so keep it short for an unstable
      airframe); a longer stall is skipped: simulated time pauses by it, counted as an overrun
    read_only: true
    validation: {bounds: [0.0, 10.0]}
  realtime_start_answers:
    type: integer
    default: 50
    unit: answers
    description: >-
      realtime: the initial state is held (and published) until the controller has answered that many held
      states in a row promptly (each answer's measurement one of the two newest published states, no
      period without one), so integration begins on a loop that keeps up; 0: integration begins at the
      first active command
    read_only: true
    validation: {bounds: [0, 100000]}
  lockstep_retransmit_period:
    type: double
    default: 0.2
    unit: s
    description: "lockstep: wall time without an answer before tick k is published again"
    validation: {bounds: [0.001, 60.0]}
  lockstep_start_subscribers:
    type: integer
    default: 0
    unit: subscribers
    description: >-
      lockstep: tick 0 goes out only once true_state has had at least this many matched subscribers (the
      noise node and a recorder that must hold the whole run: 2) at two checks in a row, one every
      lockstep_retransmit_period (a subscriber's own side of the match can complete after the plant's);
      0: at once
    read_only: true
    validation: {bounds: [0, 1000]}
  lockstep_clock_ticks:
    type: integer
    default: 1
    unit: state periods
    description: >-
      lockstep: /clock is published with the state of every n-th tick (and with every retransmitted
      tick); 1: every tick. Peers that take time from message stamps need no finer /clock
    read_only: true
    validation: {bounds: [1, 1000]}
  frame_id:
    type: string
    default: world
    description: frame_id of the published states, of pose and of body_marker
    read_only: true
  pose_rate:
    type: double
    default: 50.0
    unit: Hz
    description: >-
      rate of pose (geometry_msgs/PoseStamped of the true attitude, position zero, for RViz and Foxglove):
      the state of every n-th tick, n the nearest integer to state_rate / pose_rate (at least 1), stamped
      as that state; 0: no pose
    read_only: true
    validation: {bounds: [0.0, 100000.0]}
  body_marker:
    type: bool
    default: false
    description: >-
      also publish body_marker (visualization_msgs/Marker: a body box and a rotor disc turned by the true
      attitude) with each pose
    read_only: true
  command_auth:
    type: string
    default: "on"
    description: >-
      on: servo commands are authenticated, and the plant refuses to start without a command_key_file; off:
      every finite command is applied, unauthenticated (an explicit opt-out, reported as WARN at start and
      on /diagnostics)
    read_only: true
    validation: {one_of: ["on", "off"]}
  command_key_file:
    type: string
    default: ""
    description: >-
      file of the 32-byte key (mode 0600; ./heli keygen PATH), the stack's one key: only servo commands
      signed with it, with a timestamp newer than the last accepted one, are applied, and every true state
      is signed with it (heli_runtime.signing); needed with command_auth on (the launch file, ./heli launch
      and ./heli run make one per run when none is given)
    read_only: true
  command_max_skew:
    type: double
    default: 60.0
    unit: s
    description: >-
      largest difference between the signature timestamp of a link's first command and this node's wall
      clock (a replay to a freshly started plant is refused)
    read_only: true
    validation: {bounds: [0.001, 1.0e+6]}
  link_id:
    type: integer
    default: 2
    description: link id of the signed true_state samples (heli_runtime.signing.LINK_IDS; tells writers with the same key apart)
    read_only: true
    validation: {bounds: [0, 255]}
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
