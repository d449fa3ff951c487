# The stability map at scale (issue 16): the MPC step in lockstep over model size q, sample
# time Ts and an emulated companion `slowdown` times slower than this machine, 3 seeds each:
# 8 x 8 x 8 x 3 = 1536 flights of 20 s, and 64 models to identify (one per q and Ts). On
# this 2-core machine that is most of a day; on a cluster it is `rig sweep FILE --scheduler
# tcp://HOST:8786` (README, "Sweeps on a cluster"). Fly a subset with --grid, e.g.
#   rig sweep profiles/study_stability_map.yaml --grid nodes.companion.mpc.q=[20,50] --grid seed=[1]
# The emulation spins in the flight's own process (no cpu_affinity, so the points can share
# out the cores). Lockstep applies the measured solve time as actuation delay, so a slow
# companion's verdict depends on measured (wall) time, as it would on the real companion.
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
