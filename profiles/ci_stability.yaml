# The CI stability test (tests/test_ci_stability.py): the MPC step (q = 50) at Ts = 20, 30 and
# 40 ms, on this machine's compute (step_mpc) and on the emulated slow companion
# (companion_slow), in lockstep: the companion's compute is its calibrated model
# (nodes.companion.compute), so every verdict is exact and the same on every run and every
# machine (PX4's SITL CI runs lockstep for the same reason). No retries: a rerun gives the
# same bytes. The real-time stage (profiles/ci_realtime.yaml) checks what only real time
# shows: %CPU, deadline misses, seq gaps.
# The verdicts are what this rig measures (docs/thesis.md), not the thesis's.
# Every point that is not stable gets its cause from a lockstep twin (rig/analysis/cause.py);
# the test asserts the cause too: the slow companion fails at 20 ms because of compute, and
# the seed's design (profiles/step_mpc_seed_design.yaml: the fc's velocity loop at 50 Hz and
# the input-rate weight per step) fails at 20 ms by design, with instant compute too: its
# swing grows slowly (marginal; it was unstable before the fc took PX4's integrator reset in
# acceleration offboard and its anti-windup rule, docs/px4_differences.md).
# The MPC's weights are per unit of time (rig/control/mpc.py), so the three Ts are one
# controller; the fast and slow points are stable at 30 and 40 ms with the fc's velocity loop
# at 50 or 100 Hz (docs/answer.md).
name: ci_stability
mode: lockstep
set: [duration_s=20]
grid:
  base: [step_mpc.yaml, companion_slow.yaml, step_mpc_seed_design.yaml]
  nodes.companion.ts_s: [0.02, 0.03, 0.04]
expect:
  base=step_mpc,ts_s=0.02: stable
  base=step_mpc,ts_s=0.03: stable
  base=step_mpc,ts_s=0.04: stable
  base=companion_slow,ts_s=0.02: unstable  # the ~22 ms update does not fit 20 ms: compute
  base=companion_slow,ts_s=0.03: stable
  base=companion_slow,ts_s=0.04: stable
  base=step_mpc_seed_design,ts_s=0.02: marginal  # the swing grows slowly (damping ratio -0.008), with instant compute too: control design
  base=step_mpc_seed_design,ts_s=0.03: stable
  base=step_mpc_seed_design,ts_s=0.04: stable
figures: [cpu_vs_ts, stability_map]
