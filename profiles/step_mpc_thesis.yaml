# The MPC step with the thesis's weights unchanged (velocity 1.5, swing rate 15, angle 0,
# input 0.1, input rate 10) and the Kalman's first tuning (proc_std [0.002, 0.001]): for
# comparison with step_mpc, whose velocity weight (3.75) and model trust are this rig's
# tuning. Same model, vehicle, payload, step and seed. It damps the swing as well but the
# velocity rises ~2x slower than under the PID (docs/thesis.md, "MPC tuning").
name: step_mpc_thesis
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}   # a cable, damped by air drag (0.012 N s/m)
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion:
    controller: mpc
    ts_s: 0.03
    mpc: {q: 50, method: dmdc, formulation: condensed, horizon_s: 8.0, control_horizon_s: 4.0,
          w_velocity: 1.5, w_swing_rate: 15.0, w_swing: 0.0, w_input: 0.1, w_input_rate: 10.0,
          proc_std: [0.002, 0.001]}
