# The real-time stage of the CI stability test (tests/test_ci_stability.py): real processes,
# real Zenoh, real solver, the wall clock. The test asserts compute and transport facts only
# (the slow companion's %CPU falling with Ts, its deadline misses at 20 ms, zero seq gaps),
# never a verdict: verdicts are lockstep's (profiles/ci_stability.yaml). 4 s flights: the
# compute facts need a hundred ticks or more, not the step's settling.
name: ci_realtime
mode: realtime
set: [duration_s=4, "expect.verdict=any"]
grid:
  base: [step_mpc.yaml, companion_slow.yaml]
  nodes.companion.ts_s: [0.02, 0.03]
figures: [cpu_vs_ts]
