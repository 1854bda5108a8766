# ROS parameters of the heli stack, lockstep mode: the paper's scenario (config/scenarios/paper.yaml)
# as heli_bringup.stack_parameters maps it, checked against each node's parameter declarations.
# Generated, do not edit: python -m heli_bringup.generate_parameters. SI units: rad, rad/s, Hz, s.
/**/plant_simulator:
  ros__parameters:
    timing_mode: lockstep
    physics_rate: 1000.0
    state_rate: 500.0
    model: default
    disturbance_seed: 7
    disturbance_coefficients: [0.37490453339533303, 0.10278619903042452, 0.22431430975480648, 0.7747928100094081,
      0.6998337150887746, 0.1264465546037381]
    disturbance_frequency: 10.0
    initial_state: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    duration: 100.0
    attitude_limit: 1.3962634015954636
    command_delay_ticks: 0
    lockstep_clock_ticks: 1
    actuators: false
/**/sensor_noise:
  ros__parameters:
    use_sim_time: false
    noise_mode: sigma
    sigma_eta: [0.0003902674850578181, 0.0005854012275867271, 0.0007805349701156362]
    sigma_eta_dot: [3.902674850578181e-05, 5.854012275867272e-05, 7.805349701156363e-05]
    seed: 1
    expected_rate: 500.0
    drop_fraction: 0.0
    drop_seed: 0
/**/reference_generator:
  ros__parameters:
    use_sim_time: false
    timing_mode: lockstep
    rate: 500.0
    lockstep_lookahead_ticks: 1
    shape: sine
    amplitude: [0.17453292519943295, 0.2617993877991494, 0.3490658503988659]
    frequency: 0.1
    phase: 0.0
    offset: [0.0, 0.0, 0.0]
/**/rise_controller:
  ros__parameters:
    use_sim_time: false
    timing_mode: lockstep
    rate: 500.0
    law: rise
    k: [2.8, 1.3, 4.75]
    beta: [3.6, 1.5, 4.2]
    alpha: [1.0, 1.0, 1.0]
    windup_limit: [0.0, 0.0, 0.0]
    d: [1.0, -1.0, -1.0]
