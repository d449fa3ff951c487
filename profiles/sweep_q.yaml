# Seed Figures 7.19 and 7.20: companion %CPU and %RAM against model size q (Ts = 30 ms),
# each point a real-time MPC step run with processes and the monitor.
name: sweep_q
base: step_mpc.yaml
mode: realtime
set: [duration_s=20]
grid:
  nodes.companion.mpc.q: [10, 20, 30, 40, 50, 60, 70]
figures: [cpu_vs_q, ram_vs_q, solve_vs_q, step_overlay]
