# The worked controller plug-in: an LQR on the identified DMDc model (examples/lqr_companion.py),
# the same North velocity step and plant as step_mpc (its model: dmdc q = 50, Ts = 30 ms).
# In lockstep its compute time is the `work` model below (rig calibrate on a real-time run of
# this profile: docs/bring_your_own.md); in real time it is measured.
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
