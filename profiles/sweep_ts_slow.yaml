# Seed Figure 7.21 on the emulated slow companion: %CPU against Ts (q = 50).
name: sweep_ts_slow
base: companion_slow.yaml
mode: realtime
set: [duration_s=20]
grid:
  nodes.companion.ts_s: [0.02, 0.025, 0.03, 0.035, 0.04]
figures: [cpu_vs_ts, step_overlay, stability_map]
