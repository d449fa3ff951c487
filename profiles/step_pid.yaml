# The PID baseline: hover at 2 m, then a 1 m/s North step at t = 5 s, tracked by the fc's
# PX4 velocity PID (the companion streams velocity setpoints at 50 Hz).
name: step_pid
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}   # a cable, damped by air drag (0.012 N s/m)
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion: {controller: pid, ts_s: 0.02}
# The PID leaves the swing to the cable's air drag (damping ratio 0.056 after the step,
# below 1 deg 8.2 s after it; lockstep, seed 1): "stable". On the thesis's joint-damped
# payload (--set payload.damping_nms=0.003 --set payload.drag_ns_m=0) the swing is pumped to a
# limit cycle and the verdict is "marginal". No expectation.
expect: {verdict: any}
