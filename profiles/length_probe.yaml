# A recording for the white-box cable-length estimate (rig estimate-length): hover, then a
# 0.5 s North acceleration pulse and zero acceleration after it, so the frame is
# force-driven (free-floating) and the payload swings at omega^2 = (g/l)(M+m)/M.
name: length_probe
duration_s: 60
seed: 3
# The default payload, a cable damped by air drag on the mass: nothing but the tension acts on
# the frame. With the thesis's joint damping instead (profiles/*_joint_damped.yaml) its torque
# tilts the frame at the swing frequency and shifts that frequency by about -2.7 % (the
# estimator then reads the length about 7 % long). A hook below the CoM (payload.hook_below_m)
# shifts it too: `rig estimate-length --hook-below-m` corrects for it.
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}
scenario: {kind: accel_pulse, hover_alt_m: 2.0, step_time_s: 3.0, pulse_mps2: 1.0, pulse_s: 0.5}
nodes:
  companion: {controller: pid, ts_s: 0.02}
expect: {verdict: any}
