# The CI stability test (tests/test_ci_stability.py): the MPC step (q = 50) in real time at
# Ts = 20, 30 and 40 ms, on this machine (step_mpc) and on the emulated slow companion
# (companion_slow). The expected verdicts are what this rig measures (README, "The study"),
# not the thesis's. Points measured on the stable/marginal edge on this 2-core machine are
# declared not_unstable (stable or marginal); the crossover itself is asserted by the test.
# retries: on this shared 2-core VM, vCPU stalls of 0.1-0.3 s (the companion reports them
# as odometry_stale, or as a solve_max of hundreds of ms) can tip a 30 ms point on the
# self-excited default plant (README, "The payload's damping") over its edge; a CI run failed
# on base=companion_slow,ts_s=0.03 so. A point off its expectation is flown again, up to
# twice; results.csv keeps every attempt's verdict, and a point off on all three fails.
name: ci_stability
mode: realtime
set: [duration_s=20]
retries: 2
grid:
  base: [step_mpc.yaml, companion_slow.yaml]
  nodes.companion.ts_s: [0.02, 0.03, 0.04]
expect:
  base=step_mpc,ts_s=0.02: not_stable        # unstable even with instant compute: see README
  base=step_mpc,ts_s=0.03: not_unstable      # stable in 4 of 5 real-time runs
  base=step_mpc,ts_s=0.04: stable
  base=companion_slow,ts_s=0.02: not_stable  # the solve (~24 ms) does not fit 20 ms
  base=companion_slow,ts_s=0.03: not_unstable
  base=companion_slow,ts_s=0.04: not_unstable
figures: [cpu_vs_ts, stability_map]
