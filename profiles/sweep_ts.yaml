# Seed Figure 7.21: companion %CPU against sample time Ts (q = 50).
name: sweep_ts
base: step_mpc.yaml
mode: realtime
set: [duration_s=20]
grid:
  nodes.companion.ts_s: [0.02, 0.025, 0.03, 0.035, 0.04]
figures: [cpu_vs_ts, step_overlay, stability_map]
