# The seed's design, the CI stability test's variant point (profiles/ci_stability.yaml):
# step_mpc with the fc's velocity loop at 50 Hz (the seed's figure; PX4 runs it on every
# EKF2 update, ~100 Hz) and the input-rate weight on the per-step change Du at every Ts (the
# seed's cost: the rate term's share scales with Ts^2, 0.44x at 20 ms against 30 ms). At
# Ts = 20 ms this loop oscillates with instant compute too: a control design failure
# (docs/answer.md). Either fix alone makes it stable.
name: step_mpc_seed_design
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}   # a cable, damped by air drag (0.012 N s/m)
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  fc: {velocity_hz: 50}
  companion:
    controller: mpc
    ts_s: 0.03
    # step_mpc's MPC, its input-rate weight on Du (input_rate_ref_ts_s: 0)
    mpc: {q: 50, method: dmdc, formulation: condensed, horizon_s: 8.0, control_horizon_s: 4.0, input_rate_ref_ts_s: 0}
