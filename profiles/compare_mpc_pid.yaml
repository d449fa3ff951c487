# Seed Figures 7.22 and 7.23: the velocity step and payload angle, MPC (q = 50, Ts = 30 ms)
# against the PID baseline, same vehicle, payload and seed, in real time.
name: compare_mpc_pid
mode: realtime
set: [duration_s=20]
grid:
  base: [step_pid.yaml, step_mpc.yaml]
figures: [step_overlay]
