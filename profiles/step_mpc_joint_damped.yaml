# The thesis's payload as it was modelled: viscous damping 0.003 N m s in the cable joint and no
# air drag, instead of the default cable (air drag 0.012 N s/m on the mass, no joint torque).
# The joint's damping torque acts on the frame too, the fc's attitude loop answers it with a
# tilt in phase with the swing rate, and that tilt's thrust pumps the swing: a self-excited
# swing that grows to a limit cycle (docs/thesis.md, "The payload"). The MPC's model is
# identified on this plant (a training flight with this payload) when it is absent.
# The PID on it: `rig up profiles/step_pid.yaml --set payload.damping_nms=0.003
# --set payload.drag_ns_m=0`.
name: step_mpc_joint_damped
duration_s: 20
seed: 1
payload: {kind: single, mass_kg: 0.2, length_m: 0.5, damping_nms: 0.003, drag_ns_m: 0.0}
scenario: {kind: step, hover_alt_m: 2.0, step_time_s: 5.0, step_velocity_mps: 1.0}
nodes:
  companion:
    controller: mpc
    ts_s: 0.03
    mpc: {q: 50, method: dmdc, formulation: condensed, horizon_s: 8.0, control_horizon_s: 4.0}
