# The real-time stage of the CI stability test (tests/test_ci_stability.py): real processes,
# real Zenoh, real solver, the wall clock. It asserts compute and transport facts only (%CPU
# falling with Ts, the slow companion's deadline misses at 20 and 30 ms, zero seq gaps), never
# a verdict: verdicts are lockstep's (profiles/ci_stability.yaml). 5 s flights: the compute
# facts need a few hundred ticks, not the step's settling.
name: ci_realtime
mode: realtime
set: [duration_s=5, "expect.verdict=any"]
grid:
  base: [step_mpc.yaml, companion_slow.yaml]
  nodes.companion.ts_s: [0.02, 0.03]
figures: [cpu_vs_ts]
