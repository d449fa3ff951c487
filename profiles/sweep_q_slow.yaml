# Seed Figures 7.19 and 7.20 on the emulated slow companion (companion_slow.yaml): %CPU and
# %RAM of the companion against q at Ts = 30 ms, where q = 70 no longer fits the period.
name: sweep_q_slow
base: companion_slow.yaml
mode: realtime
set: [duration_s=20]
grid:
  nodes.companion.mpc.q: [10, 20, 30, 40, 50, 60, 70]
figures: [cpu_vs_q, ram_vs_q, solve_vs_q, stability_map]
