# PX4 SITL's first run, on the rig: the vehicle stands landed and disarmed on the ground at
# PX4 SITL's Zurich home, and the fc answers a MAVSDK / MAVROS / QGroundControl client on
# MAVLink (docs/mavlink.md). Fly it without the rig's companion, with your own script:
#   rig up profiles/sitl_ground.yaml --except companion --set link.fc_url=udpout:127.0.0.1:14540
#   python tests/mavsdk_scripts/takeoff_and_land.py udpin://127.0.0.1:14540
name: sitl_ground
duration_s: 120
seed: 1
payload: {kind: none}        # a ground start needs no payload (the cable model cannot go slack)
scenario: {kind: step, start: ground, hover_alt_m: 2.5, step_time_s: 0.0, step_velocity_mps: 0.0}
# MAVSDK cannot sign MAVLink 2 frames, so this link is unsigned, and the fc takes commands on it
# from the ids a script written as MAVSDK's examples has (a ground station: system 245,
# component 190) only; keep it on loopback (docs/mavlink.md)
link: {mode: mavlink, signing: false, companion_sysid: 245, companion_compid: 190}
nodes:
  companion: {controller: pid, ts_s: 0.02}
expect: {verdict: any}
