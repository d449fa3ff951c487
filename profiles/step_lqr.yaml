# The worked controller plug-in: an LQR on the identified DMDc model (examples/lqr_companion.py),
# the same North velocity step and plant as step_mpc (its model: dmdc q = 50, Ts = 30 ms).
# In lockstep its compute time is the `work` model below (rig calibrate on a real-time run of
# this profile: docs/bring_your_own.md); in real time it is measured.
# Lockstep, seed 1: stable, rise 1.34 s, swing peak 5.5 deg (step_mpc: 1.49 s, 4.7 deg);
# real time (one run): stable, rise 1.34 s, swing peak 5.6 deg, update p50 0.17 ms.
name: step_lqr
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion:
    controller: "examples.lqr_companion:LqrCompanion"
    ts_s: 0.03
    mpc: {q: 50, method: dmdc}   # which identified model the plug-in gets
    # `rig calibrate` on a real-time run of this profile (668 ticks on the shared 2-core
    # development VM, load ~7): 0.166 ms per update, no solver iterations
    compute:
      model: work
      base_s: 0.000166
      per_iter_s: 0.0
      residual_quantiles_s: [-4.793e-05, -3.915e-05, -3.149e-05, -2.286e-05, -1.06e-05,
        0.0, 1.125e-05, 2.123e-05, 3.288e-05, 5.325e-05, 0.003208]
