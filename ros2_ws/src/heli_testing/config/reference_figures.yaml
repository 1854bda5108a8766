# The deterministic figures of the paper's scenario, one row per configuration of the table.
# Written by `python -m heli_testing.reference_figures --measure` (offline runs); the offline and
# lockstep tests pin their runs to these values (relative 1e-6) and docs/figures.md is made from
# them. overrides: the scenario overrides of the row; options: the same as ./heli options.
rows:
- name: rise_500hz
  label: RISE, 500 Hz control
  options: ''
  overrides: {}
  metrics:
    diverged: false
    divergence_time_s: null
    rms_e1_deg:
      roll: 0.0036150409391501525
      pitch: 0.009009777906991865
      yaw: 0.04424374576833898
    max_abs_e1_deg:
      roll: 0.011551412429610953
      pitch: 0.028551585437095652
      yaw: 0.11356810081134786
    peak_abs_delta:
      delta_lon: 0.3563233679158032
      delta_lat: 0.16875950374307527
      delta_ped: 6.080706269290942
- name: rise_1khz
  label: RISE, 1 kHz
  options: --control-rate 1000
  overrides:
    control_rate: 1000.0
  metrics:
    diverged: false
    divergence_time_s: null
    rms_e1_deg:
      roll: 0.0018239253108597061
      pitch: 0.003956490046190671
      yaw: 0.022436903055426827
    max_abs_e1_deg:
      roll: 0.005587265478490913
      pitch: 0.01210884786244441
      yaw: 0.06592817374272583
    peak_abs_delta:
      delta_lon: 0.35574763408612203
      delta_lat: 0.1686341424835479
      delta_ped: 5.979249718575768
- name: rise_200hz
  label: RISE, 200 Hz
  options: --control-rate 200
  overrides:
    control_rate: 200.0
  metrics:
    diverged: false
    divergence_time_s: null
    rms_e1_deg:
      roll: 0.01271969786859188
      pitch: 0.019944729931173372
      yaw: 0.08359608021646353
    max_abs_e1_deg:
      roll: 0.040284886083391785
      pitch: 0.06186085028631162
      yaw: 0.19931423399852788
    peak_abs_delta:
      delta_lon: 0.35963949256332683
      delta_lat: 0.1731183651510377
      delta_ped: 6.314013595724442
- name: rise_100hz
  label: RISE, 100 Hz
  options: --control-rate 100
  overrides:
    control_rate: 100.0
  metrics:
    diverged: false
    divergence_time_s: null
    rms_e1_deg:
      roll: 0.033616010953127905
      pitch: 0.06193887769771294
      yaw: 0.6417635244778777
    max_abs_e1_deg:
      roll: 0.09219815158739349
      pitch: 0.1780399035019822
      yaw: 1.4810600771192761
    peak_abs_delta:
      delta_lon: 0.37584098259413046
      delta_lat: 0.18496602428019282
      delta_ped: 6.644129778601616
- name: d_identity
  label: D = I
  options: --variant d_identity
  overrides:
    controller.variant: d_identity
  metrics:
    diverged: true
    divergence_time_s: 0.091
    rms_e1_deg:
      roll: 1.2456310832768813
      pitch: 16.171651935883318
      yaw: 22.785845088658697
    max_abs_e1_deg:
      roll: 4.352118189452475
      pitch: 58.70504297685152
      yaw: 78.6414135249047
    peak_abs_delta:
      delta_lon: 17.84583528396147
      delta_lat: 116.75618917051828
      delta_ped: 543.1465404528161
- name: pid
  label: PID, beta = 0
  options: --variant pid
  overrides:
    controller.variant: pid
  metrics:
    diverged: false
    divergence_time_s: null
    rms_e1_deg:
      roll: 0.06430510933232242
      pitch: 0.49151696425322855
      yaw: 2.9332286333165096
    max_abs_e1_deg:
      roll: 0.11632664570187733
      pitch: 0.8965253738361295
      yaw: 3.7543087148834933
    peak_abs_delta:
      delta_lon: 0.33058953636545013
      delta_lat: 0.14624660205682333
      delta_ped: 5.871192372103027
- name: super_twisting
  label: super-twisting (declared gains)
  options: --set controller.law=super_twisting
  overrides:
    controller.law: super_twisting
  metrics:
    diverged: false
    divergence_time_s: null
    rms_e1_deg:
      roll: 0.0047760680976630335
      pitch: 0.004673003138379971
      yaw: 0.00722900690153474
    max_abs_e1_deg:
      roll: 0.013235426422055805
      pitch: 0.013580989604382893
      yaw: 0.02337204617595796
    peak_abs_delta:
      delta_lon: 0.3730196276574467
      delta_lat: 0.18198320542687926
      delta_ped: 6.609356736666152
