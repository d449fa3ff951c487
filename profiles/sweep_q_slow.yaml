# Seed Figures 7.19 and 7.20 on the emulated slow companion (companion_slow.yaml): %CPU and
# %RAM of the companion against q at Ts = 30 ms, where q = 70 no longer fits the period.
name: sweep_q_slow
base: companion_slow.yaml
mode: realtime
# basis work, slowdown 40: each q's cost is this machine's measured CPU per solver iteration at
# that q, times 40 (companion_slow's own `basis: model` is its compute model fitted at q = 50,
# which does not grow with q)
set: [duration_s=20, nodes.companion.emulation.basis=work, nodes.companion.emulation.slowdown=40]
grid:
  nodes.companion.mpc.q: [10, 20, 30, 40, 50, 60, 70]
figures: [cpu_vs_q, ram_vs_q, solve_vs_q, stability_map]
