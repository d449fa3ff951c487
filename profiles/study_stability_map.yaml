# The stability map at scale: the MPC step in lockstep over model size q, sample
# time Ts and an emulated companion `slowdown` times slower than this machine, 3 seeds each:
# 8 x 8 x 8 x 3 = 1536 flights of 20 s, and 64 models to identify (one per q and Ts): about
# 5.5 CPU-s a flight on the 2-core development machine, 2.3 CPU-hours plus the models, and
# 10 h of wall time there when it is shared (a 27-point subset took 10.6 min on 2 workers at
# load 15). On a cluster: `rig sweep FILE --scheduler tcp://HOST:8786` (docs/sweeps.md). Fly a subset with --grid, e.g.
#   rig sweep profiles/study_stability_map.yaml --grid nodes.companion.mpc.q=[20,50] --grid seed=[1]
# Lockstep's compute model (`nodes.companion.compute`, `work` by default: slowdown x
# (base_s + iterations x per_iter_s), calibrated with `rig calibrate`) turns the slowdown into
# modelled solve times, so the map is the same on every machine and worker.
name: study_stability_map
base: step_mpc.yaml
mode: lockstep
set: [duration_s=20]
grid:
  nodes.companion.mpc.q: [10, 20, 30, 40, 50, 60, 70, 80]
  nodes.companion.ts_s: [0.015, 0.02, 0.025, 0.03, 0.035, 0.04, 0.045, 0.05]
  nodes.companion.emulation.slowdown: [1, 5, 10, 20, 30, 40, 50, 60]
  seed: [1, 2, 3]
figures: [study_map]
