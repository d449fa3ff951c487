# A companion that is a program: examples/mavsdk_offboard.py (MAVSDK, offboard velocity legs),
# started by the rig as the companion and connected over MAVLink to the fc's companion
# endpoint ($RIG_MAVSDK_URL). Real time only: a program has no compute model for lockstep.
name: mavsdk_offboard
duration_s: 25
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5}
# the rig's reference: hover (a step of 0); the program flies its own legs and stops, so the
# verdict's end-of-flight checks (crash, swing, velocity back to 0) apply to it
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 0.0}
# MAVSDK cannot sign MAVLink 2 frames: this link is unsigned, and the fc takes commands from
# MAVSDK's ids only (system 1, component 195); it stays on loopback (docs/mavlink.md)
link: {mode: mavlink, signing: false, companion_compid: 195}
nodes:
  companion:
    command: [python, examples/mavsdk_offboard.py]
    ready_timeout_s: 20
expect: {verdict: any}
