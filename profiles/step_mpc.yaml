# The thesis's HITL result (seed, Figures 7.22 and 7.23): the same North velocity step as
# step_pid, flown by the swing-damping MPC on a DMDc model (q = 50, Ts = 30 ms) that sends
# North acceleration setpoints in offboard mode. East and altitude stay on the fc's PID.
# If the model is absent it is built first: a PID training flight (profiles/train_pid.yaml)
# and DMDc identification.
name: step_mpc
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5, damping_nms: 0.003}
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion:
    controller: mpc
    ts_s: 0.03
    mpc: {q: 50, method: dmdc, formulation: condensed, horizon_s: 8.0, control_horizon_s: 4.0}
expect: {verdict: stable}
