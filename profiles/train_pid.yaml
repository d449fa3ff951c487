# Training flight for system identification (rig identify): seeded random North velocity
# steps of both signs under the PX4 velocity PID. Every step kicks the swing mode again.
# 120 s of sim time: identification trains on the first 70 s and holds out the last 50 s
# (as the thesis). Runs at twice real time: the PID pass-through has no compute to measure.
name: train_pid
duration_s: 120
seed: 7
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}   # a cable, damped by air drag (0.012 N s/m)
scenario: {kind: random_steps, hover_alt_m: 2.0, step_time_s: 3.0, amplitude_mps: 1.5,
           hold_min_s: 2.0, hold_max_s: 6.0}
nodes:
  sim: {time_scale: 2.0}
  companion: {controller: pid, ts_s: 0.02}
expect: {verdict: any}
