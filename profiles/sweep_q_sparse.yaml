# Seed Figure 7.19 with the QP formulation in which the model size enters the problem: the
# sparse QP (states as decision variables, 2q states per step over 267 steps). The condensed
# QP's size does not depend on q (133 inputs), so its %CPU is flat in q (sweep_q); the sparse
# one grows with q until it no longer fits the period.
name: sweep_q_sparse
base: step_mpc.yaml
mode: realtime
set: [duration_s=20, nodes.companion.mpc.formulation=sparse, nodes.companion.mpc.solver=osqp, nodes.companion.mpc.solve_time_frac=0.9]
grid:
  nodes.companion.mpc.q: [10, 20, 30, 40, 50, 60, 70]
figures: [cpu_vs_q, ram_vs_q, solve_vs_q, stability_map]
