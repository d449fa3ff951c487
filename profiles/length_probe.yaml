# A recording for the white-box cable-length estimate (rig estimate-length): hover, then a
# 0.5 s North acceleration pulse and zero acceleration after it, so the frame is
# force-driven (free-floating) and the payload swings at omega^2 = (g/l)(M+m)/M.
name: length_probe
duration_s: 60
seed: 3
# Joint damping is off here: the cable joint's damping torque acts on the frame, the fc's attitude
# loop answers it with a small tilt (about 2 deg) at the swing frequency, and that horizontal
# thrust shifts the swing frequency by about -2.7 % (measured; the estimator then reads the
# length about 7 % long). With damping 0 the frame is truly force-driven.
payload: {kind: single, mass_kg: 0.2, length_m: 0.5, damping_nms: 0.0}
scenario: {kind: accel_pulse, hover_alt_m: 2.0, step_time_s: 3.0, pulse_mps2: 1.0, pulse_s: 0.5}
nodes:
  companion: {controller: pid, ts_s: 0.02}
expect: {verdict: any}
