# The thesis's HITL result (seed, Figures 7.22 and 7.23): the same North velocity step as
# step_pid, flown by the swing-damping MPC on a DMDc model (q = 50, Ts = 30 ms) that sends
# North acceleration setpoints in offboard mode, with East acceleration 0 and the altitude by
# position (PX4 needs x and y in pairs and every axis set: docs/px4_differences.md).
# If the model is absent it is built first: a PID training flight (profiles/train_pid.yaml)
# and DMDc identification.
name: step_mpc
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}   # a cable, damped by air drag (0.012 N s/m)
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion:
    controller: mpc
    ts_s: 0.03
    # Estimator: steady-state Kalman filter on the delay model with an input (acceleration)
    # disturbance (MpcCfg defaults estimator=kalman, disturbance_model=input): with the
    # default sensor noise the raw-history estimator leaves a ~1.6 Hz, poorly damped loop.
    # Weights: the thesis's (velocity 1.5, swing rate 15, input 0.1, input rate 10) except
    # the velocity weight, 3.75 here (MpcCfg's default), with a Kalman that trusts the model
    # more (proc_std [0.001, 0.0005]). With the thesis's 1.5 the velocity rises ~2x slower
    # than the PID's (profiles/step_mpc_thesis.yaml). On the default plant (the cable) 3.75
    # rises 1.43-1.47x slower with the swing RMS 0.49-0.51x the PID's: on the corner of
    # the tuning bars (lockstep, 4 training seeds x 2 flight seeds: docs/thesis.md, "MPC tuning").
    # An input-rate weight of 15 trades the same way but makes each solve cheaper, which
    # moves the slow companion's compute crossover (the CI stability points).
    mpc: {q: 50, method: dmdc, formulation: condensed, horizon_s: 8.0, control_horizon_s: 4.0}
