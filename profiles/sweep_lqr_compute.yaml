# The LQR plug-in (profiles/step_lqr.yaml) against its compute time: a fixed update time from
# 1 ms to nearly one Ts (30 ms), in lockstep: the setpoint reaches the fc that much later.
name: sweep_lqr_compute
base: step_lqr.yaml
mode: lockstep
set: [duration_s=20, nodes.companion.compute.model=fixed]
grid:
  nodes.companion.compute.fixed_s: [0.001, 0.01, 0.02, 0.029]
figures: [step_overlay]
