# The MPC step on an emulated slower companion (thesis: a Jetson Nano at 82.8 % CPU for
# q = 50, Ts = 30 ms). Each solve is made `slowdown` times as costly: the companion spins
# after the solve until it has used slowdown x (iterations x this machine's low-percentile
# CPU per iteration) (`basis: work`), and the solver's time limit is divided by the factor,
# so it gives up when the slow CPU would. The companion runs alone on CPU 1 (`isolate`),
# everything else on CPU 0, as if it were its own computer. slowdown 40 makes the q = 50
# solve ~20 ms (median, measured in companion/stats on the 2-core development machine);
# the companion then uses ~64 % of its core at Ts = 30 ms and ~95 % at Ts = 20 ms.
name: companion_slow
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}   # a cable, damped by air drag (0.012 N s/m)
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion:
    controller: mpc
    ts_s: 0.03
    # OSQP, not the default DAQP: the slowdown and the compute calibration below were measured
    # with OSQP's ~10-20 ADMM iterations per solve (a warm DAQP solve is ~1 active-set
    # iteration, ~1/20 of the CPU: the same slowdown would leave the deadline far away)
    mpc: {q: 50, method: dmdc, formulation: condensed, solver: osqp, solve_time_frac: 1.0}
    emulation: {slowdown: 40, basis: work, cpu_affinity: [1], isolate: true}
    # lockstep's compute model, per unit slowdown (x 40 here): `rig calibrate` of a real-time
    # run of this profile with OSQP (run 20261216T154249Z_companion_slow_02f790, 645 ticks,
    # on the shared 2-core development machine; coefficients fitted on its quietest 90 %)
    compute: {model: work, base_s: 5.706e-05, per_iter_s: 2.401e-05}
expect: {verdict: stable}
