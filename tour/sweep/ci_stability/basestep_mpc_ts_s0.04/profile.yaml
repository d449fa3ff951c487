name: step_mpc
duration_s: 20.0
seed: 1
vehicle:
  name: honeybee
payload:
  kind: single
  mass_kg: 0.2
  length_m: 0.5
  damping_nms: 0.0
  mass2_kg: 0.1
  length2_m: 0.6
  drag_ns_m: 0.012
  hook_below_m: 0.0
wind:
  mean_ned_mps:
  - 0.0
  - 0.0
  - 0.0
  gust_std_mps: 0.0
  gust_tau_s: 2.0
noise:
  pos_m: 0.005
  vel_mps: 0.01
  att_rad: 0.002
  rate_radps: 0.005
  swing_rad: 0.002
scenario:
  kind: step
  hover_alt_m: 2.0
  step_time_s: 5.0
  step_velocity_mps: 1.0
  amplitude_mps: 1.5
  hold_min_s: 2.0
  hold_max_s: 6.0
  dither_mps2: 0.0
  dither_hold_s: 0.3
  pulse_mps2: 1.0
  pulse_s: 0.5
nodes:
  sim:
    physics_hz: 1000.0
    publish_hz: 250.0
    time_scale: 1.0
    esc_timeout_s: 0.5
  fc:
    velocity_hz: 50.0
    offboard_timeout_s: 1.0
    status_hz: 10.0
    odometry_hz: 125.0
  companion:
    controller: mpc
    ts_s: 0.04
    mpc:
      model: ''
      q: 50
      method: dmdc
      formulation: condensed
      solver: daqp
      horizon_s: 8.0
      control_horizon_s: 4.0
      w_velocity: 3.75
      w_swing_rate: 15.0
      w_swing: 0.0
      w_input: 0.1
      w_input_rate: 10.0
      solve_time_frac: 0.5
      adaptive_rho: false
      estimator: kalman
      disturbance_model: input
      dist_std: 0.003
      proc_std:
      - 0.001
      - 0.0005
      disturbance_gain: 0.1
    emulation:
      cpu_affinity: []
      isolate: false
      cpu_quota_percent: 0.0
      slowdown: 1.0
      basis: work
    compute:
      model: auto
      base_s: 0.000374
      per_iter_s: 3.5e-06
      residual_quantiles_s: []
      fixed_s: 0.001
  monitor:
    rate_hz: 50.0
  recorder:
    flush_s: 1.0
    chunk_kib: 1024
zenoh:
  listen: []
  connect: []
  config_file: ''
link:
  mode: zenoh
  transport: udp
  baud: 921600
  device: ''
  buffer_bytes: 4096
  fc_url: ''
  companion_url: ''
  gcs_url: ''
  odometry_hz: 100.0
  lockstep_latency_s: 0.0003
supervise:
  restart: []
  continue_on_failure: []
  max_restarts: 3
  restart_delay_s: 0.2
foxglove:
  enabled: false
  port: 8765
  scene_hz: 30.0
expect:
  verdict: any
