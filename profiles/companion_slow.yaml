# The MPC step on an emulated slower companion (thesis: a Jetson Nano at 82.8 % CPU for
# q = 50, Ts = 30 ms). Each solve costs what the compute model below says the slow companion
# needs for its iterations (`basis: model`): slowdown x (base_s + iterations x per_iter_s).
# In real time the companion spins until its update has used that much CPU, and the solver's
# time limit cuts on that modelled time; in lockstep the same model is the virtual time. So
# the emulated companion is equally slow on any machine, and real time adds only what real
# time has: the solver's iterations on real-time data, preemption, jitter, transport. The
# companion runs alone on CPU 1 (`isolate`), everything else on CPU 0, as if it were its own
# computer. The model is this machine's whole update (fixed part and OSQP iterations, fitted
# by `rig calibrate`) made 35 times slower, a uniformly slower CPU, near the thesis's Jetson
# load (82.8 % of Ts = 30 ms): 20.9 ms at OSQP's 10 iterations, 26.1 ms at 20, 31.3 ms at 30.
# It misses every 20 ms deadline and fits 30 ms unless a solve needs 30 iterations (real
# time: ~80 % of its core at 30 ms); the 3.9 ms left at 20 iterations is what a real-time
# run at 30 ms has for preemption and jitter.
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
    emulation: {slowdown: 35, basis: model, cpu_affinity: [1], isolate: true}
    # the compute model, per unit slowdown (x 35 here): `rig calibrate` of a real-time run of
    # step_mpc with OSQP at Ts 30 ms and slowdown 1 (run 20261216T184354Z_step_mpc_c3ee55, 669
    # ticks, iterations 10..20; on the 2-core development machine shared with other work, so
    # the fixed part may be high; the fit is on its quietest 90 %)
    compute: {model: work, base_s: 4.495e-04, per_iter_s: 1.487e-05}
expect: {verdict: stable}
