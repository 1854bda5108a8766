# Parameters of the sensor_noise node, each declared once (format: heli_runtime/param_schema.py).
node: sensor_noise
executable: sensor_noise
description: turns the plant's true state into the measured state (white Gaussian noise, seeded)
parameters:
  noise_mode:
    type: string
    default: snr
    description: >-
      snr: sigma from snr_db and the signal RMS; sigma: sigma_eta and sigma_eta_dot as given; off: pass
      the true state through
    read_only: true
    validation: {one_of: [snr, sigma, 'off']}
  snr_db:
    type: double
    default: 50.0
    unit: dB
    description: signal-to-noise ratio per channel
    read_only: true
    validation: {bounds: [-40.0, 200.0]}
  signal_rms_eta:
    type: double_array
    default: [0.0]
    unit: rad
    description: >-
      RMS of the reference angle per channel; [0.0] (one value): the RMS of reference_generator's default
      sine, amplitude / sqrt(2)
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 10.0], unset: [0.0]}
  signal_rms_eta_dot:
    type: double_array
    default: [0.0]
    unit: rad/s
    description: >-
      RMS of the reference rate per channel; [0.0] (one value): the RMS of reference_generator's default
      sine, frequency amplitude / sqrt(2)
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 100.0], unset: [0.0]}
  sigma_eta:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: rad
    description: "noise_mode sigma: angle noise standard deviation"
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 10.0]}
  sigma_eta_dot:
    type: double_array
    default: [0.0, 0.0, 0.0]
    unit: rad/s
    description: "noise_mode sigma: rate noise standard deviation"
    read_only: true
    validation: {fixed_size: 3, bounds: [0.0, 100.0]}
  seed:
    type: integer
    default: 1
    description: seed of the noise generator
    read_only: true
    validation: {bounds: [0, 4294967295]}
  drop_fraction:
    type: double
    default: 0.0
    description: >-
      fraction of measurements deliberately not forwarded (fault injection: message loss; in lockstep a
      dropped tick goes out on the plant's retransmit); the plant's initial state (tick 0) is never dropped
    read_only: true
    validation: {bounds: [0.0, 1.0]}
  expected_rate:
    type: double
    default: 500.0
    unit: Hz
    description: >-
      rate of the incoming true state (the plant's state_rate): diagnostics count a measurement that takes
      longer than its period as a deadline miss
    read_only: true
    validation: {bounds: [0.1, 100000.0]}
  drop_seed:
    type: integer
    default: 0
    description: seed of the message-loss draw
    read_only: true
    validation: {bounds: [0, 4294967295]}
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
  command_auth:
    type: string
    default: "on"
    description: >-
      on: true_state samples are authenticated (signed by the plant with the key of command_key_file),
      and the node refuses to start without a command_key_file; off: every finite sample is used,
      unauthenticated (an explicit opt-out, reported as WARN at start and on /diagnostics)
    read_only: true
    validation: {one_of: ["on", "off"]}
  command_key_file:
    type: string
    default: ""
    description: >-
      file of the 32-byte key (mode 0600; ./heli keygen PATH), the stack's one key: only true states signed
      with it, newer than the last accepted one, are used, and every measurement is signed with it
      (heli_runtime.signing); needed with command_auth on (the launchers make one per run)
    read_only: true
  command_max_skew:
    type: double
    default: 60.0
    unit: s
    description: >-
      largest difference between the signature timestamp of a link's first true_state sample and this node's
      wall clock (a replay to a freshly started node is refused)
    read_only: true
    validation: {bounds: [0.001, 1.0e+6]}
  link_id:
    type: integer
    default: 3
    description: link id of the signed measured_state samples (heli_runtime.signing.LINK_IDS; tells writers with the same key apart)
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
