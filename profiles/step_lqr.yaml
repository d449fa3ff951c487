# The worked controller plug-in: an LQR on the identified DMDc model (examples/lqr_companion.py),
# the same North velocity step and plant as step_mpc (its model: dmdc q = 50, Ts = 30 ms).
# In lockstep its compute time is the `work` model below (rig calibrate on a real-time run of
# this profile: docs/bring_your_own.md); in real time it is measured.
# Lockstep, seed 1: stable, rise 1.34 s, swing peak 5.5 deg (step_mpc: 1.49 s, 4.7 deg).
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
    # `rig calibrate` on a real-time run of this profile (630 ticks, on the shared 2-core
    # development VM under heavy load): 0.155 ms per update, no solver iterations
    compute:
      model: work
      base_s: 0.0001553
      per_iter_s: 0.0
      residual_quantiles_s: [-3.175e-05, -1.91e-05, -1.44e-05, -1.115e-05, -7.481e-06,
        0.0, 1.144e-05, 2.464e-05, 3.937e-05, 5.822e-05, 0.000544]
