# The CI stability test (tests/test_ci_stability.py): the MPC step (q = 50) at Ts = 20, 30 and
# 40 ms, on this machine's compute (step_mpc) and on the emulated slow companion
# (companion_slow), in lockstep: the companion's compute is its calibrated model
# (nodes.companion.compute), so every verdict is exact and the same on every run and every
# machine (PX4's SITL CI runs lockstep for the same reason). No retries: a rerun gives the
# same bytes. The real-time stage (profiles/ci_realtime.yaml) checks what only real time
# shows: %CPU, deadline misses, seq gaps.
# The verdicts are what this rig measures (docs/thesis.md), not the thesis's.
name: ci_stability
mode: lockstep
set: [duration_s=20]
grid:
  base: [step_mpc.yaml, companion_slow.yaml]
  nodes.companion.ts_s: [0.02, 0.03, 0.04]
expect:
  base=step_mpc,ts_s=0.02: unstable        # unstable even with instant compute: see docs/thesis.md
  base=step_mpc,ts_s=0.03: stable
  base=step_mpc,ts_s=0.04: stable
  base=companion_slow,ts_s=0.02: unstable  # the ~22 ms update does not fit 20 ms
  base=companion_slow,ts_s=0.03: stable
  base=companion_slow,ts_s=0.04: stable
figures: [cpu_vs_ts, stability_map]
